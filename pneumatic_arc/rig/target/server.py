"""The reference I/O target's socket and clock: the simulator behind the rig protocol, in its own process.

It does what docs/rig_protocol.md asks of a target and nothing more, so a bridge tested against it
is tested against the document (the rule names are the document's). The rules themselves, which
session is open, which command is valid, what a period's command is and what is counted, are
:class:`~pneumatic_arc.rig.target.rules.TargetRules`'; this module gives them datagrams and time:

- real time: it owns the clock (its own loop, ``time.monotonic`` deadlines, no ROS); at each tick
  it has the rules choose the command of the period and drives the simulator with it;
- lockstep (simulators only): it integrates a period once the command answering the waiting sample
  is in, and re-sends that sample every :data:`~pneumatic_arc.rig.target.rules.RESEND_S` (L3);
- it is a simulator in the sense of R3: it computes a period at the tick that ends it, with the
  command newest then;
- it serves its sessions one after the other (``sessions``), each with a fresh simulator.
"""

from __future__ import annotations

import contextlib
import ctypes
import select
import socket
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from pneumatic_arc import strict_json
from pneumatic_arc.experiment.scenario import Scenario
from pneumatic_arc.rig.link import protocol as p
from pneumatic_arc.rig.target.config import TargetConfig
from pneumatic_arc.rig.target.rules import RESEND_S, TargetRules
from pneumatic_arc.rig.target.simulator import SimRig

SPIN_S = 50e-6
"""Real time: the last part of a period is polled, not slept (a sleep overshoots by 20-50 µs here).

Measured here, a 1 kHz loop of this kind alone: polling the last 150 µs puts the ticks 1.5 µs late
at p50 and 2.9 µs at p99 for 145 µs of CPU a period; the last 50 µs 2.8 / 32 µs for 47 µs of CPU.
On a machine the target shares with the graph (the reference target on this 2-core one), the
100 µs a period are worth more to the graph: 10 s over UDP, a process a node, three alternating
pairs, 857 / 591 / 644 against 828 / 1104 / 785 periods without a fresh command, p99 1.90-1.99
against 2.02-2.73 ms, the target's CPU 0.21-0.22 against 0.28-0.30 ms a period."""
UNTIL_BYE = 2**32 - 1
"""The periods a session of ``periods`` 0 (until BYE) may run at most: the sample index's range."""


class ReferenceTarget:
    """Serves sessions of ``scenario`` on the bound UDP socket ``sock``, one at a time."""

    Rules: type[TargetRules] = TargetRules
    """The protocol's rules it follows (a test gives a subclass that breaks one)."""
    resend_s = RESEND_S
    """An unanswered sample is re-sent this often (R1, L3)."""

    def __init__(self, scenario: Scenario, sock: socket.socket, config: TargetConfig) -> None:
        self.scenario = scenario
        self.sock = sock
        self.sock.setblocking(False)
        self.config = config
        self.rig = SimRig(scenario, config.seed)
        self.periods = UNTIL_BYE if config.until_bye else self.rig.periods
        self.buffer = bytearray(2048)
        self.sequence = 0
        """E7: every datagram sent since the target started, whatever its session."""
        self.served = 0
        """Sessions served to their end."""
        self.rules = self.Rules(config, period_ns=self.rig.period_ns, periods=self.rig.periods, send=self._send)
        self.mode = self.rules.mode
        self.t0 = 0.0
        self.status = 0
        self.applied: tuple[int, float, float] = (-1, 5.0, 5.0)
        """What the valves got in the last period: the command's sample (-1: safe state), both voltages."""
        self._last_sample: tuple[int, int, float, float, float, float, float] = (0, 0, 0.0, 0.0, 0.0, 0.0, 0.0)

    @property
    def stats(self) -> dict[str, Any]:
        """The open (or the last) session's statistics."""
        return self.rules.stats

    # --- datagrams ---------------------------------------------------------------------------
    def _send(self, datagram: p.Datagram, to: Any = None) -> None:
        with contextlib.suppress(OSError):  # the bridge's port closed meanwhile (ICMP): the link's loss
            self.sock.sendto(p.encode(datagram, self.sequence), to if to is not None else self.rules.peer)
        self.sequence += 1

    def _receive(self, timeout_s: float) -> str | None:
        """Take one datagram within ``timeout_s`` (the rules answer it); 'stopped' on the session's BYE."""
        # select's timeout is a timeval (µs); a socket timeout would be rounded up to whole ms by poll()
        if not select.select((self.sock,), (), (), max(timeout_s, 0.0))[0]:
            return None
        try:
            n, addr = self.sock.recvfrom_into(self.buffer)
        except (BlockingIOError, ConnectionRefusedError):
            return None
        return self.rules.take(bytes(self.buffer[:n]), addr, time.monotonic())

    # --- the sessions --------------------------------------------------------------------------
    def serve(self) -> dict[str, Any]:
        """Serve one session to its end; the statistics (also written by the caller)."""
        _timer_slack(1000)
        end = self._open()
        if end is None:
            end = self._lockstep() if self.mode == p.Mode.LOCKSTEP else self._realtime()
        self.applied = (-1, *self.rules.safe)  # X2: the safe state at once
        return self.rules.close(end)

    def serve_sessions(self, on_end: Any = None) -> dict[str, Any]:
        """Serve ``config.sessions`` sessions (0: until interrupted), each with a fresh simulator; ``on_end(stats)``
        after each. The last session's statistics."""
        while True:
            stats = self.serve()
            self.served += 1
            if on_end is not None:
                on_end(stats)
            if self.config.sessions and self.served >= self.config.sessions:
                return stats
            self.rules.reset()
            self.rig = SimRig(self.scenario, self.config.seed)
            self.applied, self.status = (-1, 5.0, 5.0), 0

    def finish(self) -> dict[str, Any]:
        """The statistics as JSON-ready values."""
        return self.rules.finish()

    def _open(self) -> str | None:
        """IDLE and OPEN: the handshake, then START; how the session ended if it ended before START."""
        rules = self.rules
        while rules.peer is None or not rules.started:
            end = self._receive(0.5)
            if rules.silent(time.monotonic()):
                return 'timeout'
            if end == 'stopped':
                return end
        self.applied = (-1, *rules.safe)
        return None

    def _sample(self, time_ns: int | None = None) -> None:
        """Read the sensors and send the sample; ``time_ns`` since the epoch (R5), default the simulated time."""
        r = self.rig.sample()
        self._last_sample = (r.index, r.time_ns if time_ns is None else time_ns, r.pressure_a_pa, r.pressure_b_pa,
                             r.supply_pressure_pa, r.position_m, r.velocity_m_per_s)
        self.rules.sent_sample(r.index, time.monotonic())  # N9 times from the sending: the instant before it
        self._send_again()

    def _send_again(self) -> None:
        """Send the newest sample (again: the same payload, the noise drawn once; a new sequence number)."""
        self._send(p.Sample(self.rules.session, *self._last_sample, self.status, *self.applied))

    def _apply(self, safe_by_watchdog: bool, periods: int) -> None:
        """Hold the period's command (the rules': the newest, or the safe state) for ``periods`` periods."""
        index, u_a, u_b, self.status = self.rules.period_command(safe_by_watchdog, periods, self._last_sample[2:4])
        self.applied = (index, u_a, u_b)
        self.rig.hold(u_a, u_b, periods)
        self.rules.stats['periods'] = self.rig.index

    def _lockstep(self) -> str:
        rules = self.rules
        self._sample()
        sent = time.monotonic()
        while self.rig.index < self.periods:
            end = self._receive(self.resend_s - (time.monotonic() - sent))
            if rules.silent(time.monotonic()):
                return 'timeout'
            if end == 'stopped':
                return end
            if rules.held[0] == self.rig.index:
                self._apply(False, 1)
                if self.rig.index < self.periods:
                    self._sample()
                    sent = time.monotonic()
            elif time.monotonic() - sent >= self.resend_s:
                self._send_again()
                sent = time.monotonic()
        return 'finished'

    def _wait_for_sample_0(self) -> str | None:
        """R1: sample 0, re-sent every ``resend_s`` until a valid command answers it; how the session ended if
        it did."""
        rules = self.rules
        self._sample(0)
        sent = time.monotonic()
        while not rules.fresh:  # sample 0 waits for the whole graph to answer once
            if self._receive(self.resend_s - (time.monotonic() - sent)) == 'stopped':
                return 'stopped'
            if rules.silent(time.monotonic()):
                return 'timeout'  # the graph never answered sample 0
            if time.monotonic() - sent >= self.resend_s and not rules.fresh:
                self._send_again()
                sent = time.monotonic()
        return None

    def _realtime(self) -> str:
        end = self._wait_for_sample_0()
        if end is not None:
            return end
        self.t0 = self.rules.last_valid_at  # R2: the epoch
        cpu_started, first = time.process_time(), self.rig.index
        period = self.rig.period_s
        while self.rig.index < self.periods:
            k = self.rig.index
            deadline = self.t0 + (k + 1) * period
            while (remaining := deadline - time.monotonic()) > 0:
                # sleep in select to SPIN_S before the deadline, then poll: the tick lands within a few µs
                if self._receive(remaining - SPIN_S if remaining > SPIN_S else 0.0) == 'stopped':
                    return 'stopped'
            if self.rules.silent(time.monotonic()):
                return 'timeout'
            self._tick(k, deadline)
        self.rules.stats['cpu_ms_per_period'] = ((time.process_time() - cpu_started) * 1e3
                                                 / max(1, self.rig.index - first))
        return 'finished'

    def _tick(self, k: int, deadline: float) -> None:
        """The tick after sample k: the periods that passed (R4), the watchdog (W1-W2), the counts, the next sample."""
        rules = self.rules
        now = time.monotonic()
        period = self.rig.period_s
        periods = min(max(1, int((now - self.t0) / period) - k), self.periods - k)
        rules.count_tick(periods, ends=k + periods >= self.periods)
        stale = rules.watchdog(now)
        if stale and not rules.in_watchdog:
            rules.trip(k, now, deadline)
        rules.in_watchdog = stale
        self._apply(stale, periods)
        if periods > 1:
            self.status |= p.STATUS_OVERRUN
        if self.rig.index < self.periods:
            # R5: the instant of the tick, whose state the simulator has just computed (at least m periods)
            self._sample(max(self.rig.index * self.rig.period_ns, round((now - self.t0) * 1e9)))


@contextlib.contextmanager
def target_process(scenario_path: Path, *, mode: str, stats: Path, listen: str = '127.0.0.1:0',
                   wrapper: Sequence[str] = (), extra: Sequence[str] = ()) -> Iterator[tuple[Any, tuple[str, int]]]:
    """``pneumatic-arc rig-target`` in its own process (behind ``wrapper``, e.g. ``ip netns exec HOST``),
    with the (host, port) it printed it listens on; killed on the way out if it still runs."""
    import subprocess
    import sys

    from pneumatic_arc.rig.link.address import parse_address

    proc = subprocess.Popen([*wrapper, sys.executable, '-m', 'pneumatic_arc.cli', 'rig-target', str(scenario_path),
                             '--listen', listen, '--mode', mode, '--stats', str(stats), *extra],
                            stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()  # "rig-target: listening on udp://HOST:PORT (...)"
        yield proc, parse_address(line.split('listening on ')[1].split()[0])
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait(timeout=10)


def _timer_slack(ns: int) -> None:
    """Linux: wake-ups of this thread may be ``ns`` late at most (the default slack is 50 µs)."""
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL(None).prctl(29, ns, 0, 0, 0)  # PR_SET_TIMERSLACK


def write_stats(stats: dict[str, Any], path: Path) -> None:
    """The target's statistics file (JSON)."""
    path.write_text(strict_json.dumps(stats, indent=2) + '\n')

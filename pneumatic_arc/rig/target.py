"""The reference I/O target: the simulator behind the rig protocol, in its own process.

It does what docs/rig_protocol.md asks of a target and nothing more, so a bridge tested against it
is tested against the document (the rule names below are the document's):

- it serves one session: HELLO, WELCOME, START, the periods, then STATS and BYE three times (X3);
  a HELLO repeated is answered with the same WELCOME (H6), any other with REFUSE 4 (S2);
- real time: it owns the clock (its own loop, ``time.monotonic`` deadlines, no ROS); at each tick
  it takes the newest valid command (C1-C4), and puts both valves in the safe state by itself when no
  valid command has come for the session's watchdog (W1);
- lockstep (simulators only): it integrates a period once the command answering the waiting sample
  is in, and re-sends that sample every :data:`RESEND_S` (L3);
- it is a simulator in the sense of R3: it computes a period at the tick that ends it, with the
  command newest then;
- it vents a chamber above its own hard limit, whatever the bridge commands (V1);
- it ends the session itself when the bridge has been silent for its session timeout (S6), and
  answers the bridge's BYE with its STATS (X1-X3);
- every datagram that fails the receiver's checks is counted (N6) and dropped.
"""

from __future__ import annotations

import contextlib
import ctypes
import select
import socket
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from plant_sim.param_spec import ParameterError, param, validate
from pneumatic_arc import __version__, strict_json
from pneumatic_arc.experiment.scenario import Scenario
from pneumatic_arc.realtime import LatencyHistogram
from pneumatic_arc.rig import protocol as p
from pneumatic_arc.rig.bridge_params import (
    MODES,
    WATCHDOG_MAX_S,
    check_pressure_limit,
    check_watchdog,
    pressure_limit,
)
from pneumatic_arc.rig.sim import SimRig

SPIN_S = 50e-6
"""Real time: the last part of a period is polled, not slept (a sleep overshoots by 20-50 µs here).

Measured here, a 1 kHz loop of this kind alone: polling the last 150 µs puts the ticks 1.5 µs late
at p50 and 2.9 µs at p99 for 145 µs of CPU a period; the last 50 µs 2.8 / 32 µs for 47 µs of CPU.
On a machine the target shares with the graph (the reference target on this 2-core one), the
100 µs a period are worth more to the graph: 10 s over UDP, a process a node, three alternating
pairs, 857 / 591 / 644 against 828 / 1104 / 785 periods without a fresh command, p99 1.90-1.99
against 2.02-2.73 ms, the target's CPU 0.21-0.22 against 0.28-0.30 ms a period."""
RESEND_S = 0.05
"""An unanswered sample (lockstep, or sample 0 before the clock starts) is re-sent this often (R1, L3)."""
COPIES = 3
COPY_SPACING_S = 0.01
"""The closing STATS and BYE go out :data:`COPIES` times, this far apart (X3)."""
MIN_VOLTAGE_V, MAX_VOLTAGE_V = 0.0, 10.0
"""The valve voltages this target takes (WELCOME's range)."""
UNTIL_BYE = 2**32 - 1
"""The periods a session of ``periods`` 0 (until BYE) may run at most: the sample index's range."""


MAX_TRIPS_LISTED = 100
"""The statistics list the period and the reaction of the first this many watchdog trips."""
ENDS = {'finished': p.ByeReason.FINISHED, 'stopped': p.ByeReason.STOPPED, 'timeout': p.ByeReason.ERROR}
"""How a session ended (the statistics' ``end``) and the BYE reason the target sends for it (X1)."""


@dataclass(frozen=True)
class TargetConfig:
    """The reference target's own settings (the command line of ``pneumatic-arc rig-target``), checked
    by the bridge's rules (:mod:`pneumatic_arc.rig.bridge_params`): finite, in range, and, against the
    scenario it serves (:meth:`check_against`), physical."""

    mode: str = param('realtime', unit='', doc='lockstep | realtime')
    watchdog_ms: int = param(50, unit='ms', lo=1, hi=round(WATCHDOG_MAX_S * 1e3),
                             doc='the longest watchdog the target accepts from a HELLO')
    max_pressure_pa: float = pressure_limit(9.0e5, doc="the target's hard limit on either chamber: above it "
                                                       'that valve vents at 0 V')
    session_timeout_s: float = param(10.0, unit='s', lo=2.0, hi=3600.0,
                                     doc='no datagram of the open session from the bridge for this long: the session '
                                         'ends (docs/rig_protocol.md S6, BYE 2)')
    until_bye: bool = param(False, unit='', doc="WELCOME periods 0: run until the bridge's BYE instead of the "
                                                "scenario's periods")
    seed: int = param(-1, unit='', lo=-1, hi=2**31 - 1, doc="noise seed; -1: the scenario's")
    identity: str = param(f'pneumatic_arc rig-target {__version__}', unit='', doc='the identity its WELCOME gives')

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            msg = f"rig-target: mode must be 'lockstep' or 'realtime', not {self.mode!r}."
            raise ParameterError(msg)
        validate(self, 'rig-target')

    def check_against(self, scenario: Scenario) -> None:
        """The rules that need the scenario, the bridge's: a watchdog of at least one period, a pressure
        limit the rig's pressure sensor can see."""
        check_watchdog('rig-target: watchdog_ms', self.watchdog_ms * 1e-3, period_s=scenario.period_s, in_ms=True)
        check_pressure_limit('rig-target: max_pressure_pa', self.max_pressure_pa,
                             ambient_pa=scenario.plant.ambient_pressure_pa,
                             sensor_range_pa=scenario.plant.pressure_sensor_range_pa)


class ReferenceTarget:
    """Serves one session of ``scenario`` on the bound UDP socket ``sock``."""

    def __init__(self, scenario: Scenario, sock: socket.socket, config: TargetConfig) -> None:
        self.scenario = scenario
        self.sock = sock
        self.sock.setblocking(False)
        self.config = config
        self.rig = SimRig(scenario, config.seed)
        self.periods = UNTIL_BYE if config.until_bye else self.rig.periods
        self.mode = p.Mode.LOCKSTEP if config.mode == 'lockstep' else p.Mode.REALTIME
        self.buffer = bytearray(2048)
        self.sequence = 0
        self.peer: Any = None
        self.session = 0
        self.welcome: p.Welcome | None = None
        self.watchdog_s = config.watchdog_ms * 1e-3
        self.safe = (5.0, 5.0)
        self.latency = LatencyHistogram()
        self.sent_at: dict[int, float] = {}
        self.stats: dict[str, Any] = {
            'identity': config.identity, 'mode': config.mode, 'periods': 0, 'commands_applied': 0,
            'missed_periods': 0, 'safe_state_periods': 0, 'watchdog_trips': 0, 'watchdog_reaction_ms_max': None,
            'watchdog_trip_at': [],
            'bad_datagrams': 0, 'bad_datagrams_outside_session': 0, 'stale_commands': 0, 'overruns': 0,
            'venting_periods': 0, 'end': None, 'cpu_ms_per_period': None}
        # the newest valid command: (sample it answers, valve A, valve B, safe flag), and when it came
        self.held: tuple[int, float, float, bool] = (-1, 5.0, 5.0, True)
        self.applied: tuple[int, float, float] = (-1, 5.0, 5.0)
        """What the valves got in the last period: the command's sample (-1: safe state), both voltages."""
        self.newest_sent = -1
        """The newest sample index sent (C2: a command may answer it or an older one)."""
        self.last_valid_at = 0.0
        self.heard_at = 0.0
        """When a well-formed datagram of the open session last came (S6)."""
        self.fresh = False
        self.in_watchdog = False
        self.started = False
        self.t0 = 0.0
        self.status = 0
        self._last_sample: tuple[int, int, float, float, float, float, float] = (0, 0, 0.0, 0.0, 0.0, 0.0, 0.0)

    # --- datagrams ---------------------------------------------------------------------------
    def _send(self, datagram: p.Datagram, to: Any = None) -> None:
        with contextlib.suppress(OSError):  # the bridge's port closed meanwhile (ICMP): the link's loss
            self.sock.sendto(p.encode(datagram, self.sequence), to if to is not None else self.peer)
        self.sequence += 1

    def _refuse(self, session: int, reason: p.Refusal, text: str, to: Any) -> None:
        self._send(p.Refuse(session, reason, p.VERSION, text), to)

    def _bad(self) -> None:
        """A datagram that failed the checks F1-F9: the session's count while one is open (N6)."""
        self.stats['bad_datagrams' if self.peer is not None else 'bad_datagrams_outside_session'] += 1

    def _receive(self, timeout_s: float) -> tuple[p.Datagram, Any] | None:
        """One well-formed datagram within ``timeout_s``, or None; a bad one is counted (and refused for a version)."""
        # select's timeout is a timeval (µs); a socket timeout would be rounded up to whole ms by poll()
        if not select.select((self.sock,), (), (), max(timeout_s, 0.0))[0]:
            return None
        try:
            n, addr = self.sock.recvfrom_into(self.buffer)
        except (BlockingIOError, ConnectionRefusedError):
            return None
        try:
            _, datagram = p.decode(bytes(self.buffer[:n]), p.TO_TARGET)
        except p.VersionError as exc:  # H7: answered in this version, whatever the datagram was
            self._bad()
            self._refuse(0, p.Refusal.VERSION, f'this target speaks version {p.VERSION}, not {exc.version}', addr)
            return None
        except p.ProtocolError:
            self._bad()
            return None
        return datagram, addr

    def _hello(self, hello: p.Hello, addr: Any) -> None:
        if self.peer is not None:
            if addr == self.peer and hello.session == self.session and self.welcome is not None:
                self._send(self.welcome)  # H6: the same WELCOME, nothing else changes
            else:
                self._refuse(hello.session, p.Refusal.BUSY, 'the target serves another session', addr)
            return
        reason = self._refusal(hello)
        if reason is not None:
            self._refuse(hello.session, reason[0], reason[1], addr)
            return
        self.peer, self.session = addr, hello.session
        self.heard_at = time.monotonic()
        self.watchdog_s = hello.watchdog_ms * 1e-3
        self.safe = (hello.safe_voltage_a_v, hello.safe_voltage_b_v)
        self.held = (-1, *self.safe, True)
        self.applied = (-1, *self.safe)
        self.welcome = p.Welcome(self.session, self.rig.period_ns, hello.watchdog_ms,
                                 0 if self.config.until_bye else self.rig.periods, MIN_VOLTAGE_V, MAX_VOLTAGE_V,
                                 self.config.max_pressure_pa, self.config.identity)
        self._send(self.welcome)

    def _refusal(self, hello: p.Hello) -> tuple[p.Refusal, str] | None:
        """H2's checks, in the document's order: mode, period, watchdog, safe voltages."""
        if hello.mode != self.mode:
            asked = hello.mode.name.lower()
            return p.Refusal.MODE, f'this target runs {self.config.mode}, the bridge asked for {asked}'
        if hello.period_ns != self.rig.period_ns:
            return p.Refusal.PERIOD, (f'this target samples every {self.rig.period_ns} ns, the bridge asked for '
                                      f'{hello.period_ns} ns')
        if not (hello.watchdog_ms >= 1 and hello.watchdog_ms * 1_000_000 >= self.rig.period_ns
                and hello.watchdog_ms <= self.config.watchdog_ms):
            return p.Refusal.WATCHDOG, (f'watchdog {hello.watchdog_ms} ms is outside 1 period..'
                                        f'{self.config.watchdog_ms} ms, the target\'s limit')
        if not all(MIN_VOLTAGE_V <= v <= MAX_VOLTAGE_V for v in (hello.safe_voltage_a_v, hello.safe_voltage_b_v)):
            return p.Refusal.SAFE_VOLTAGE, f'safe voltages must be within {MIN_VOLTAGE_V:g}..{MAX_VOLTAGE_V:g} V'
        return None

    def _handle(self, datagram: p.Datagram, addr: Any) -> str | None:
        """Take one well-formed datagram (the target table of the document); 'stopped' on the bridge's BYE."""
        if isinstance(datagram, p.Hello):
            if self.peer is not None and addr == self.peer and datagram.session == self.session:
                self.heard_at = time.monotonic()
            self._hello(datagram, addr)
            return None
        if self.peer is None or getattr(datagram, 'session', None) != self.session or addr != self.peer:
            if isinstance(datagram, (p.Command, p.Start)):  # S4; a BYE of another session is dropped
                self._refuse(getattr(datagram, 'session', 0), p.Refusal.NO_SESSION, 'no such session', addr)
            return None
        self.heard_at = time.monotonic()
        if isinstance(datagram, p.Bye):
            return 'stopped'
        if isinstance(datagram, p.Start):
            self.started = True  # S7: a START after the first is a probe, nothing more
        elif isinstance(datagram, p.Command):
            self._command(datagram)
        return None

    def _command(self, c: p.Command) -> None:
        """C1-C4: valid, it is the newest command; else stale."""
        if c.answers > self.newest_sent or c.answers <= self.held[0] or not all(
                MIN_VOLTAGE_V <= v <= MAX_VOLTAGE_V for v in (c.valve_a_v, c.valve_b_v)):
            self.stats['stale_commands'] += 1  # from the future, repeated or older, out of range (or NaN)
            return
        now = time.monotonic()
        self.held = (c.answers, c.valve_a_v, c.valve_b_v, bool(c.flags & p.COMMAND_SAFE_STATE))
        self.last_valid_at = now
        self.fresh = True
        self.stats['commands_applied'] += 1
        sent = self.sent_at.pop(c.answers, None)
        if sent is not None:
            self.latency.add(now - sent)

    def _silent(self) -> bool:
        """S6: the bridge has sent nothing of the session for the session timeout."""
        return time.monotonic() - self.heard_at > self.config.session_timeout_s

    # --- the session ---------------------------------------------------------------------------
    def serve(self) -> dict[str, Any]:
        """Serve one session to its end; the statistics (also written by the caller)."""
        _timer_slack(1000)
        end = self._open()
        if end is None:
            end = self._lockstep() if self.mode == p.Mode.LOCKSTEP else self._realtime()
        self.stats['end'] = end
        return self._close(ENDS[end])

    def _open(self) -> str | None:
        """IDLE and OPEN: the handshake, then START; how the session ended if it ended before START."""
        while self.peer is None or not self.started:
            got = self._receive(0.5)
            if self.peer is not None and self._silent():
                return 'timeout'
            if got is not None and self._handle(*got) == 'stopped':
                return 'stopped'
        return None

    def _close(self, reason: p.ByeReason) -> dict[str, Any]:
        """X2-X3: the safe state, then STATS and BYE three times 10 ms apart; the statistics."""
        self.applied = (-1, *self.safe)
        stats = self.finish()
        summary = p.Stats(self.session, *(int(stats[k]) for k in (
            'periods', 'commands_applied', 'missed_periods', 'safe_state_periods', 'watchdog_trips',
            'bad_datagrams', 'stale_commands', 'overruns')),
            *(round(1e3 * (stats[k] or 0.0)) for k in ('latency_p50_ms', 'latency_p99_ms')))
        for copy in range(COPIES):
            if copy:
                time.sleep(COPY_SPACING_S)
            self._send(summary)
            self._send(p.Bye(self.session, reason))
        return stats

    def _sample(self, time_ns: int | None = None) -> None:
        """Read the sensors and send the sample; ``time_ns`` since the epoch (R5), default the simulated time."""
        r = self.rig.sample()
        self._last_sample = (r.index, r.time_ns if time_ns is None else time_ns, r.pressure_a_pa, r.pressure_b_pa,
                             r.supply_pressure_pa, r.position_m, r.velocity_m_per_s)
        self.newest_sent = r.index
        self._send_again()
        self.sent_at[r.index] = time.monotonic()
        if len(self.sent_at) > 2000:
            for old in [s for s in self.sent_at if s < r.index - 1000]:
                del self.sent_at[old]

    def _apply(self, safe_by_watchdog: bool, periods: int) -> None:
        """Hold the newest command (or the safe state) for ``periods`` periods; vent above the hard limit."""
        index, u_a, u_b, safe = self.held
        self.status = 0
        if safe or safe_by_watchdog:
            index = -1
            u_a, u_b = self.safe
            self.status |= p.STATUS_SAFE_STATE | (p.STATUS_WATCHDOG if safe_by_watchdog else 0)
            self.stats['safe_state_periods'] += periods
        p_a, p_b = self._last_sample[2], self._last_sample[3]
        limit = self.config.max_pressure_pa
        if limit and (p_a > limit or p_b > limit):
            u_a = 0.0 if p_a > limit else u_a
            u_b = 0.0 if p_b > limit else u_b
            self.status |= p.STATUS_VENTING
            self.stats['venting_periods'] += periods
        self.applied = (index, u_a, u_b)
        self.rig.hold(u_a, u_b, periods)
        self.stats['periods'] = self.rig.index

    def _lockstep(self) -> str:
        self._sample()
        sent = time.monotonic()
        while self.rig.index < self.periods:
            got = self._receive(RESEND_S - (time.monotonic() - sent))
            if self._silent():
                return 'timeout'
            if got is None:
                if time.monotonic() - sent >= RESEND_S:
                    self._send_again()
                    sent = time.monotonic()
                continue
            if self._handle(*got) == 'stopped':
                return 'stopped'
            if self.held[0] == self.rig.index:
                self._apply(False, 1)
                if self.rig.index < self.periods:
                    self._sample()
                    sent = time.monotonic()
        return 'finished'

    def _send_again(self) -> None:
        """Send the newest sample (again: the same payload, the noise drawn once; a new sequence number)."""
        self._send(p.Sample(self.session, *self._last_sample, self.status, *self.applied))

    def _wait_for_sample_0(self) -> str | None:
        """R1: sample 0, re-sent every RESEND_S until a valid command answers it; how the session ended if it did."""
        self._sample(0)
        sent = time.monotonic()
        while not self.fresh:  # sample 0 waits for the whole graph to answer once
            got = self._receive(RESEND_S - (time.monotonic() - sent))
            if got is not None and self._handle(*got) == 'stopped':
                return 'stopped'
            if self._silent():
                return 'timeout'  # the graph never answered sample 0
            if time.monotonic() - sent >= RESEND_S and not self.fresh:
                self._send_again()
                sent = time.monotonic()
        return None

    def _realtime(self) -> str:
        end = self._wait_for_sample_0()
        if end is not None:
            return end
        self.t0 = self.last_valid_at  # R2: the epoch
        cpu_started, first = time.process_time(), self.rig.index
        period = self.rig.period_s
        while self.rig.index < self.periods:
            k = self.rig.index
            deadline = self.t0 + (k + 1) * period
            while (remaining := deadline - time.monotonic()) > 0:
                # sleep in select to SPIN_S before the deadline, then poll: the tick lands within a few µs
                got = self._receive(remaining - SPIN_S if remaining > SPIN_S else 0.0)
                if got is not None and self._handle(*got) == 'stopped':
                    return 'stopped'
            if self._silent():
                return 'timeout'
            self._tick(k, deadline)
        self.stats['cpu_ms_per_period'] = (time.process_time() - cpu_started) * 1e3 / max(1, self.rig.index - first)
        return 'finished'

    def _tick(self, k: int, deadline: float) -> None:
        """The tick after sample k: the periods that passed (R4), the watchdog (W1-W2), the counts, the next sample."""
        now = time.monotonic()
        period = self.rig.period_s
        periods = min(max(1, int((now - self.t0) / period) - k), self.periods - k)
        self.stats['overruns'] += periods - 1
        self.stats['missed_periods'] += (0 if self.fresh else 1) + periods - 1
        self.fresh = False
        stale = now - self.last_valid_at >= self.watchdog_s
        if stale and not self.in_watchdog:
            self._trip(k, now, deadline)
        self.in_watchdog = stale
        self._apply(stale, periods)
        if periods > 1:
            self.status |= p.STATUS_OVERRUN
        if self.rig.index < self.periods:
            # R5: the instant of the tick, whose state the simulator has just computed (at least m periods)
            self._sample(max(self.rig.index * self.rig.period_ns, round((now - self.t0) * 1e9)))

    def _trip(self, k: int, now: float, deadline: float) -> None:
        """A watchdog trip (W2) at the tick after sample k: counted, and its reaction listed."""
        self.stats['watchdog_trips'] += 1
        reaction = (now - self.last_valid_at) * 1e3
        worst = self.stats['watchdog_reaction_ms_max']
        self.stats['watchdog_reaction_ms_max'] = reaction if worst is None else max(worst, reaction)
        if len(self.stats['watchdog_trip_at']) < MAX_TRIPS_LISTED:
            # late_ms: how far past its deadline the tick that tripped ran (a loaded machine's share)
            self.stats['watchdog_trip_at'].append({'period': k, 'reaction_ms': round(reaction, 3),
                                                   'late_ms': round((now - deadline) * 1e3, 3)})

    def finish(self) -> dict[str, Any]:
        """The statistics as JSON-ready values."""
        self.stats['latency_p50_ms'] = self.latency.percentile_ms(50.0)
        self.stats['latency_p99_ms'] = self.latency.percentile_ms(99.0)
        return self.stats


@contextlib.contextmanager
def target_process(scenario_path: Path, *, mode: str, stats: Path, listen: str = '127.0.0.1:0',
                   wrapper: Sequence[str] = (), extra: Sequence[str] = ()) -> Iterator[tuple[Any, tuple[str, int]]]:
    """``pneumatic-arc rig-target`` in its own process (behind ``wrapper``, e.g. ``ip netns exec HOST``),
    with the (host, port) it printed it listens on; killed on the way out if it still runs."""
    import subprocess
    import sys

    from pneumatic_arc.rig.udp import parse_address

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

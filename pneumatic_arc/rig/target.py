"""The reference I/O target: the simulator behind the rig protocol, in its own process.

It does what docs/rig_protocol.md asks of a real target and nothing more, so a bridge tested
against it is tested against the document:

- it serves one session: HELLO, WELCOME, START, then the scenario's periods, then BYE;
- real time: it owns the clock (its own loop, ``time.monotonic`` deadlines, no ROS); at each
  period it applies the newest valid command, and puts both valves in the safe state by itself
  when no valid command has come for the session's watchdog;
- lockstep (simulators only): it integrates a period once the command answering the sample is
  in, and re-sends an unanswered sample every :data:`RESEND_S`;
- it vents a chamber above its own hard limit, whatever the bridge commands;
- every datagram that is not valid is counted (before a session too) and dropped.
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
"""An unanswered sample (lockstep, or sample 0 before the clock starts) is re-sent this often."""


MAX_TRIPS_LISTED = 100
"""The statistics list the period and the reaction of the first this many watchdog trips."""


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
    idle_timeout_s: float = param(10.0, unit='s', lo=0.0, lo_open=True, hi=3600.0,
                                  doc='no datagram from the bridge for this long before START or in lockstep: '
                                      'the session ends')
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
        self.mode = p.Mode.LOCKSTEP if config.mode == 'lockstep' else p.Mode.REALTIME
        self.buffer = bytearray(2048)
        self.sequence = 0
        self.peer: Any = None
        self.session = 0
        self.watchdog_s = config.watchdog_ms * 1e-3
        self.safe = (5.0, 5.0)
        self.latency = LatencyHistogram()
        self.sent_at: dict[int, float] = {}
        self.stats: dict[str, Any] = {
            'identity': config.identity, 'mode': config.mode, 'periods': 0, 'commands_applied': 0,
            'missed_periods': 0, 'safe_state_periods': 0, 'watchdog_trips': 0, 'watchdog_reaction_ms_max': None,
            'watchdog_trip_at': [],
            'bad_datagrams': 0, 'stale_commands': 0, 'overruns': 0, 'venting_periods': 0, 'end': None,
            'cpu_ms_per_period': None}
        # the newest valid command: (sample it answers, valve A, valve B, safe flag), and when it came
        self.held: tuple[int, float, float, bool] = (-1, 5.0, 5.0, True)
        self.applied: tuple[int, float, float] = (-1, 5.0, 5.0)
        """What the valves got in the last period: the command's sample (-1: safe state), both voltages."""
        self.last_valid_at = 0.0
        self.fresh = False
        self.in_watchdog = False
        self.started = False
        self.t0 = 0.0
        self.status = 0
        self.opened_at = 0.0
        self._last_sample: tuple[int, int, float, float, float, float, float] = (0, 0, 0.0, 0.0, 0.0, 0.0, 0.0)

    # --- datagrams ---------------------------------------------------------------------------
    def _send(self, datagram: p.Datagram, to: Any = None) -> None:
        self.sock.sendto(p.encode(datagram, self.sequence), to if to is not None else self.peer)
        self.sequence += 1

    def _receive(self, timeout_s: float) -> tuple[p.Datagram, Any] | None:
        """One valid datagram within ``timeout_s``, or None; a bad one is counted (and refused for a version)."""
        # select's timeout is a timeval (µs); a socket timeout would be rounded up to whole ms by poll()
        if not select.select((self.sock,), (), (), max(timeout_s, 0.0))[0]:
            return None
        try:
            n, addr = self.sock.recvfrom_into(self.buffer)
        except (BlockingIOError, ConnectionRefusedError):
            return None
        try:
            _, datagram = p.decode(bytes(self.buffer[:n]))
        except p.VersionError as exc:
            self.stats['bad_datagrams'] += 1
            self._send(p.Refuse(p.Refusal.VERSION, p.VERSION, f'this target speaks version {p.VERSION}, '
                                f'not {exc.version}'), addr)
            return None
        except p.ProtocolError:
            self.stats['bad_datagrams'] += 1
            return None
        return datagram, addr

    def _hello(self, hello: p.Hello, addr: Any) -> None:
        if self.peer is not None and (addr != self.peer or hello.session != self.session):
            self._send(p.Refuse(p.Refusal.BUSY, p.VERSION, 'the target serves another session'), addr)
            return
        reason = self._refusal(hello)
        if reason is not None:
            self._send(p.Refuse(reason[0], p.VERSION, reason[1]), addr)
            return
        self.peer, self.session = addr, hello.session
        self.watchdog_s = hello.watchdog_ms * 1e-3
        self.safe = (hello.safe_voltage_a_v, hello.safe_voltage_b_v)
        self.held = (-1, *self.safe, True)
        self.applied = (-1, *self.safe)
        self._send(p.Welcome(self.session, self.rig.period_ns, hello.watchdog_ms, self.rig.periods, 0.0, 10.0,
                             self.config.max_pressure_pa, self.config.identity))

    def _refusal(self, hello: p.Hello) -> tuple[p.Refusal, str] | None:
        if hello.mode != self.mode:
            asked = hello.mode.name.lower()
            return p.Refusal.MODE, f'this target runs {self.config.mode}, the bridge asked for {asked}'
        if hello.period_ns != self.rig.period_ns:
            return p.Refusal.PERIOD, (f'this target samples every {self.rig.period_ns} ns, the bridge asked for '
                                      f'{hello.period_ns} ns')
        if not self.rig.period_ns / 1e6 <= hello.watchdog_ms <= self.config.watchdog_ms:
            return p.Refusal.WATCHDOG, (f'watchdog {hello.watchdog_ms} ms is outside 1 period..'
                                        f'{self.config.watchdog_ms} ms, the target\'s limit')
        if not all(0.0 <= v <= 10.0 for v in (hello.safe_voltage_a_v, hello.safe_voltage_b_v)):
            return p.Refusal.WATCHDOG, 'safe voltages must be within 0..10 V'
        return None

    def _handle(self, datagram: p.Datagram, addr: Any, k: int) -> str | None:
        """Take one datagram while a session is open; 'stopped' when the bridge ended it."""
        if isinstance(datagram, p.Hello):
            self._hello(datagram, addr)
            return None
        if getattr(datagram, 'session', None) != self.session or addr != self.peer:
            if isinstance(datagram, (p.Command, p.Start)):
                self._send(p.Refuse(p.Refusal.NO_SESSION, p.VERSION, 'no such session'), addr)
            self.stats['bad_datagrams'] += 1
            return None
        if isinstance(datagram, p.Bye):
            return 'stopped'
        if isinstance(datagram, p.Start):
            self.started = True
        elif isinstance(datagram, p.Command):
            self._command(datagram, k)
        return None

    def _command(self, c: p.Command, k: int) -> None:
        if c.answers > k or c.answers <= self.held[0] or not all(0.0 <= v <= 10.0 for v in (c.valve_a_v, c.valve_b_v)):
            self.stats['stale_commands'] += 1  # repeated, older than the newest, from the future or out of range
            return
        now = time.monotonic()
        self.held = (c.answers, c.valve_a_v, c.valve_b_v, bool(c.flags & p.COMMAND_SAFE_STATE))
        self.last_valid_at = now
        self.fresh = True
        self.stats['commands_applied'] += 1
        sent = self.sent_at.pop(c.answers, None)
        if sent is not None:
            self.latency.add(now - sent)

    # --- the session ---------------------------------------------------------------------------
    def serve(self) -> dict[str, Any]:
        """Serve one session to its end; the statistics (also written by the caller)."""
        _timer_slack(1000)
        while self.peer is None or not self.started:
            got = self._receive(0.5)
            if got is None:
                if self.peer is not None and time.monotonic() - self.opened_at > self.config.idle_timeout_s:
                    self.stats['end'] = 'idle'
                    return self.finish()
                continue
            datagram, addr = got
            if self.peer is None:
                if isinstance(datagram, p.Hello):
                    self._hello(datagram, addr)
                    self.opened_at = time.monotonic()
                elif isinstance(datagram, (p.Command, p.Start)):
                    self._send(p.Refuse(p.Refusal.NO_SESSION, p.VERSION, 'no such session'), addr)
                    self.stats['bad_datagrams'] += 1
                else:
                    self.stats['bad_datagrams'] += 1
            elif self._handle(datagram, addr, -1) == 'stopped':
                self.stats['end'] = 'stopped'
                return self.finish()
        end = self._lockstep() if self.mode == p.Mode.LOCKSTEP else self._realtime()
        self.stats['end'] = end
        stats = self.finish()
        if end == 'finished':
            summary = p.Stats(self.session, *(int(stats[k]) for k in (
                'periods', 'commands_applied', 'missed_periods', 'safe_state_periods', 'watchdog_trips',
                'bad_datagrams', 'stale_commands', 'overruns')),
                *(round(1e3 * (stats[k] or 0.0)) for k in ('latency_p50_ms', 'latency_p99_ms')))
            for _ in range(3):
                self._send(summary)
                self._send(p.Bye(self.session, p.ByeReason.FINISHED))
        return stats

    def _sample(self) -> None:
        r = self.rig.sample()
        self._last_sample = (r.index, r.time_ns, r.pressure_a_pa, r.pressure_b_pa, r.supply_pressure_pa,
                             r.position_m, r.velocity_m_per_s)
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
        if p_a > self.config.max_pressure_pa or p_b > self.config.max_pressure_pa:
            u_a = 0.0 if p_a > self.config.max_pressure_pa else u_a
            u_b = 0.0 if p_b > self.config.max_pressure_pa else u_b
            self.status |= p.STATUS_VENTING
            self.stats['venting_periods'] += periods
        self.applied = (index, u_a, u_b)
        self.rig.hold(u_a, u_b, periods)
        self.stats['periods'] = self.rig.index

    def _lockstep(self) -> str:
        self._sample()
        sent = heard = time.monotonic()
        while self.rig.index < self.rig.periods:
            got = self._receive(RESEND_S - (time.monotonic() - sent))
            now = time.monotonic()
            if got is None:
                if now - heard > self.config.idle_timeout_s:
                    return 'idle'
                if now - sent >= RESEND_S:
                    self._send_again()
                    sent = now
                continue
            heard = now
            if self._handle(*got, self.rig.index) == 'stopped':
                return 'stopped'
            if self.held[0] == self.rig.index:
                self._apply(False, 1)
                if self.rig.index < self.rig.periods:
                    self._sample()
                    sent = time.monotonic()
        return 'finished'

    def _send_again(self) -> None:
        """Re-send the unanswered sample (the same bytes of measurement: the noise is drawn once)."""
        self._send(p.Sample(self.session, *self._last_sample, self.status, *self.applied))

    def _realtime(self) -> str:
        self._sample()
        sent = time.monotonic()
        started = sent
        while not self.fresh:  # sample 0 waits for the whole graph to answer once
            got = self._receive(RESEND_S - (time.monotonic() - sent))
            if got is not None and self._handle(*got, 0) == 'stopped':
                return 'stopped'
            if time.monotonic() - started > self.config.idle_timeout_s:
                return 'idle'  # the graph never answered sample 0
            if time.monotonic() - sent >= RESEND_S and not self.fresh:
                self._send_again()
                sent = time.monotonic()
        self.t0 = self.last_valid_at
        cpu_started, first = time.process_time(), self.rig.index
        period = self.rig.period_s
        while self.rig.index < self.rig.periods:
            k = self.rig.index
            deadline = self.t0 + (k + 1) * period
            while (remaining := deadline - time.monotonic()) > 0:
                # sleep in select to SPIN_S before the deadline, then poll: the tick lands within a few µs
                got = self._receive(remaining - SPIN_S if remaining > SPIN_S else 0.0)
                if got is not None and self._handle(*got, k) == 'stopped':
                    return 'stopped'
            now = time.monotonic()
            periods = min(max(1, int((now - self.t0) / period) - k), self.rig.periods - k)
            self.stats['overruns'] += periods - 1
            if not self.fresh:
                self.stats['missed_periods'] += 1
            self.stats['missed_periods'] += periods - 1
            self.fresh = False
            stale = now - self.last_valid_at > self.watchdog_s
            if stale and not self.in_watchdog:
                self.stats['watchdog_trips'] += 1
                reaction = (now - self.last_valid_at) * 1e3
                worst = self.stats['watchdog_reaction_ms_max']
                self.stats['watchdog_reaction_ms_max'] = reaction if worst is None else max(worst, reaction)
                if len(self.stats['watchdog_trip_at']) < MAX_TRIPS_LISTED:
                    # late_ms: how far past its deadline the tick that tripped ran (a loaded machine's share)
                    self.stats['watchdog_trip_at'].append({'period': k, 'reaction_ms': round(reaction, 3),
                                                           'late_ms': round((now - deadline) * 1e3, 3)})
            self.in_watchdog = stale
            self._apply(stale, periods)
            if periods > 1:
                self.status |= p.STATUS_OVERRUN
            if self.rig.index < self.rig.periods:
                self._sample()
        self.stats['cpu_ms_per_period'] = (time.process_time() - cpu_started) * 1e3 / max(1, self.rig.index - first)
        return 'finished'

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

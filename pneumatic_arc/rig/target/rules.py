"""The reference target's side of the rig protocol: no socket, no clock and no plant of its own.

:class:`TargetRules` is the target's state machine of docs/reference/rig_sessions.md (the rule
names are the document's): it is handed every datagram that came, with the time it came, and
sends through the callable it was given. It decides

- the handshake (H2's checks in order, H3, H6, H7) and which session is open (S1-S4, S7);
- whether a command is valid (C1-C4) and which is the newest;
- at a tick, the command of the period: the newest valid one or the safe state (W1, C5), and a
  chamber's venting above the hard limit (V1);
- what a session counts (N1-N9) and its closing STATS (X3).

The server (:mod:`pneumatic_arc.rig.target.server`) owns the socket, the clock and the simulator.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from pneumatic_arc.realtime import LatencyHistogram
from pneumatic_arc.rig.link import protocol as p
from pneumatic_arc.rig.target.config import TargetConfig

RESEND_S = 0.05
"""An unanswered sample (lockstep, or sample 0 before the clock starts) is re-sent this often (R1, L3)."""
COPIES = 3
COPY_SPACING_S = 0.01
"""The closing STATS and BYE go out :data:`COPIES` times, this far apart (X3)."""
MIN_VOLTAGE_V, MAX_VOLTAGE_V = 0.0, 10.0
"""The valve voltages this target takes (WELCOME's range)."""
VENTING_VOLTAGE_V = 0.0
"""A chamber above the hard limit is held here: its valve to exhaust (V1)."""
MAX_TRIPS_LISTED = 100
"""The statistics list the period and the reaction of the first this many watchdog trips."""
ENDS = {'finished': p.ByeReason.FINISHED, 'stopped': p.ByeReason.STOPPED, 'timeout': p.ByeReason.ERROR}
"""How a session ended (the statistics' ``end``) and the BYE reason the target sends for it (X1)."""
STATS_FIELDS = ('periods', 'commands_applied', 'missed_periods', 'safe_state_periods', 'watchdog_trips',
                'bad_datagrams', 'stale_commands', 'overruns')
"""The counts of the STATS datagram, in its order, as the statistics name them (N1-N8)."""

Send = Callable[[p.Datagram, Any], None]
"""Sends a datagram to an address (None: the open session's peer)."""


class TargetRules:
    """One target's sessions, one at a time: the state machine, the counts, the watchdog's decision."""

    copies = COPIES
    """The closing STATS and BYE go out this many times (X3)."""

    def __init__(self, config: TargetConfig, *, period_ns: int, periods: int, send: Send) -> None:
        self.config = config
        self.period_ns = period_ns
        self.mode = p.Mode.LOCKSTEP if config.mode == 'lockstep' else p.Mode.REALTIME
        self.periods = periods
        """N, the periods a session runs (0 in the WELCOME when the target runs until BYE)."""
        self.send = send
        self.last_closed = 0
        """The session closed last (S3): its datagrams are dropped until another opens."""
        self.reset()

    def reset(self) -> None:
        """IDLE: no session, nothing counted (the bad datagrams outside a session excepted)."""
        self.peer: Any = None
        self.session = 0
        self.welcome: p.Welcome | None = None
        self.watchdog_s = self.config.watchdog_ms * 1e-3
        self.safe = (5.0, 5.0)
        self.latency = LatencyHistogram()
        self.sent_at: dict[int, float] = {}
        outside = getattr(self, 'stats', {}).get('bad_datagrams_outside_session', 0)
        self.stats: dict[str, Any] = {
            'identity': self.config.identity, 'mode': self.config.mode, 'periods': 0, 'commands_applied': 0,
            'missed_periods': 0, 'safe_state_periods': 0, 'watchdog_trips': 0, 'watchdog_reaction_ms_max': None,
            'watchdog_trip_at': [],
            'bad_datagrams': 0, 'bad_datagrams_outside_session': outside, 'stale_commands': 0, 'overruns': 0,
            'venting_periods': 0, 'end': None, 'cpu_ms_per_period': None}
        self.held: tuple[int, float, float, bool] = (-1, 5.0, 5.0, True)
        """The newest valid command: (the sample it answers, valve A, valve B, its safe flag)."""
        self.newest_sent = -1
        """The newest sample index sent (C2: a command may answer it or an older one)."""
        self.last_valid_at = 0.0
        self.heard_at = 0.0
        """When a well-formed datagram of the open session last came (S6)."""
        self.fresh = False
        """A valid command came since the last tick (N3)."""
        self.in_watchdog = False
        self.started = False

    # --- datagrams in --------------------------------------------------------------------------
    def decode(self, data: bytes) -> p.Datagram:
        """F1-F9 as a target makes them (raises :class:`~pneumatic_arc.rig.link.protocol.ProtocolError`)."""
        return p.decode(data, p.TO_TARGET)[1]

    def take(self, data: bytes, addr: Any, now: float) -> str | None:
        """One datagram received at ``now`` from ``addr``; 'stopped' when it is the session's BYE (S5)."""
        try:
            datagram = self.decode(data)
        except p.VersionError as exc:  # H7: answered in this version, whatever the datagram was
            self._bad()
            self._refuse(0, p.Refusal.VERSION, f'this target speaks version {p.VERSION}, not {exc.version}', addr)
            return None
        except p.ProtocolError:
            self._bad()
            return None
        return self.handle(datagram, addr, now)

    def _bad(self) -> None:
        """A datagram that failed the checks F1-F9: the session's count while one is open (N6)."""
        self.stats['bad_datagrams' if self.peer is not None else 'bad_datagrams_outside_session'] += 1

    def _refuse(self, session: int, reason: p.Refusal, text: str, to: Any) -> None:
        self.send(p.Refuse(session, reason, p.VERSION, text), to)

    def handle(self, datagram: p.Datagram, addr: Any, now: float) -> str | None:
        """A well-formed datagram (the target table of the document); 'stopped' on the session's BYE."""
        session = datagram.session
        if not session:
            return None  # S1: no session is 0 (only a version refusal carries it): dropped, not counted
        ours = self.peer is not None and session == self.session and addr == self.peer
        if not ours and self.last_closed and session == self.last_closed:
            return None  # S3: a late copy of the session closed last, dropped and not counted
        if isinstance(datagram, p.Hello):
            if ours:
                self.heard_at = now
            self._hello(datagram, addr, now)
            return None
        if not ours:
            if isinstance(datagram, (p.Command, p.Start)):  # S4; a BYE of another session is dropped
                self._refuse(session, p.Refusal.NO_SESSION, 'no such session', addr)
            return None
        self.heard_at = now
        if isinstance(datagram, p.Bye):
            return 'stopped'
        if isinstance(datagram, p.Start):
            self.started = True  # S7: a START after the first is a probe, nothing more
        elif isinstance(datagram, p.Command):
            self.command(datagram, now)
        return None

    def _hello(self, hello: p.Hello, addr: Any, now: float) -> None:
        if self.peer is not None:
            if addr == self.peer and hello.session == self.session and self.welcome is not None:
                self.send(self.welcome, None)  # H6: the same WELCOME, nothing else changes
            else:
                self._refuse(hello.session, p.Refusal.BUSY, 'the target serves another session', addr)
            return
        reason = self.refusal(hello)
        if reason is not None:
            self._refuse(hello.session, reason[0], reason[1], addr)
            return
        self.peer, self.session = addr, hello.session
        self.heard_at = now
        self.watchdog_s = hello.watchdog_ms * 1e-3
        self.safe = (hello.safe_voltage_a_v, hello.safe_voltage_b_v)
        self.held = (-1, *self.safe, True)
        self.welcome = self.welcome_for(hello)
        self.send(self.welcome, None)

    def welcome_for(self, hello: p.Hello) -> p.Welcome:
        """H3: the period and the watchdog asked for, this target's range, limit and identity."""
        return p.Welcome(self.session, self.period_ns, hello.watchdog_ms, 0 if self.config.until_bye else self.periods,
                         MIN_VOLTAGE_V, MAX_VOLTAGE_V, self.config.max_pressure_pa, self.config.identity)

    def refusal(self, hello: p.Hello) -> tuple[p.Refusal, str] | None:
        """H2's checks, in the document's order: mode, period, watchdog, safe voltages."""
        if hello.mode != self.mode:
            asked = hello.mode.name.lower()
            return p.Refusal.MODE, f'this target runs {self.config.mode}, the bridge asked for {asked}'
        if hello.period_ns != self.period_ns:
            return p.Refusal.PERIOD, (f'this target samples every {self.period_ns} ns, the bridge asked for '
                                      f'{hello.period_ns} ns')
        if not (hello.watchdog_ms >= 1 and hello.watchdog_ms * 1_000_000 >= self.period_ns
                and hello.watchdog_ms <= self.config.watchdog_ms):
            return p.Refusal.WATCHDOG, (f'watchdog {hello.watchdog_ms} ms is outside 1 period..'
                                        f'{self.config.watchdog_ms} ms, the target\'s limit')
        if not all(MIN_VOLTAGE_V <= v <= MAX_VOLTAGE_V for v in (hello.safe_voltage_a_v, hello.safe_voltage_b_v)):
            return p.Refusal.SAFE_VOLTAGE, f'safe voltages must be within {MIN_VOLTAGE_V:g}..{MAX_VOLTAGE_V:g} V'
        return None

    def valid(self, c: p.Command) -> bool:
        """C2-C4: it answers a sample sent, newer than the newest valid command's, with voltages in range."""
        return c.answers <= self.newest_sent and c.answers > self.held[0] and all(
            MIN_VOLTAGE_V <= v <= MAX_VOLTAGE_V for v in (c.valve_a_v, c.valve_b_v))

    def command(self, c: p.Command, now: float) -> None:
        """C1: valid, it is the newest command (and counted, N2); else stale (N7)."""
        if not self.valid(c):
            self.stats['stale_commands'] += 1  # from the future, repeated or older, out of range (or NaN)
            return
        self.held = (c.answers, c.valve_a_v, c.valve_b_v, bool(c.flags & p.COMMAND_SAFE_STATE))
        self.last_valid_at = now
        self.fresh = True
        self.stats['commands_applied'] += 1
        sent = self.sent_at.pop(c.answers, None)
        if sent is not None:
            self.latency.add(now - sent)

    def silent(self, now: float) -> bool:
        """S6: the bridge has sent nothing of the open session for the session timeout."""
        return self.peer is not None and now - self.heard_at > self.config.session_timeout_s

    # --- samples and periods -------------------------------------------------------------------
    def sent_sample(self, index: int, now: float) -> None:
        """Sample ``index`` went out for the first time at ``now`` (C2; N9 times from here)."""
        self.newest_sent = index
        self.sent_at[index] = now
        if len(self.sent_at) > 2000:
            for old in [s for s in self.sent_at if s < index - 1000]:
                del self.sent_at[old]

    def watchdog(self, now: float) -> bool:
        """W1 at a tick: W has passed since the newest valid command was accepted."""
        return now - self.last_valid_at >= self.watchdog_s

    def count_tick(self, periods: int, *, ends: bool = False) -> None:
        """N3 and N8 at a tick that ends ``periods`` periods (more than one: it overran, R4); the tick that ``ends``
        the session (tick N) begins no period and misses none of its own."""
        self.stats['overruns'] += periods - 1
        self.stats['missed_periods'] += (0 if self.fresh or ends else 1) + periods - 1
        self.fresh = False

    def period_command(self, safe_by_watchdog: bool, periods: int, pressures_pa: tuple[float, float]
                       ) -> tuple[int, float, float, int]:
        """The command of the period(s) a tick starts: (the sample it answered, -1 for the safe state; valve A's
        and B's voltage; the status bits a sample reports for it). W1, C5 and V1; counts N4."""
        index, u_a, u_b, safe = self.held
        status = 0
        if safe or safe_by_watchdog:
            index = -1
            u_a, u_b = self.safe
            status |= p.STATUS_SAFE_STATE | (p.STATUS_WATCHDOG if safe_by_watchdog else 0)
            self.stats['safe_state_periods'] += periods
        limit = self.config.max_pressure_pa
        p_a, p_b = pressures_pa
        if limit and (p_a > limit or p_b > limit):
            u_a = VENTING_VOLTAGE_V if p_a > limit else u_a
            u_b = VENTING_VOLTAGE_V if p_b > limit else u_b
            status |= p.STATUS_VENTING
            self.stats['venting_periods'] += periods
        return index, u_a, u_b, status

    def trip(self, k: int, now: float, deadline: float) -> None:
        """A watchdog trip (W2) at the tick after sample k: counted, and its reaction listed."""
        self.stats['watchdog_trips'] += 1
        reaction = (now - self.last_valid_at) * 1e3
        worst = self.stats['watchdog_reaction_ms_max']
        self.stats['watchdog_reaction_ms_max'] = reaction if worst is None else max(worst, reaction)
        if len(self.stats['watchdog_trip_at']) < MAX_TRIPS_LISTED:
            # late_ms: how far past its deadline the tick that tripped ran (a loaded machine's share)
            self.stats['watchdog_trip_at'].append({'period': k, 'reaction_ms': round(reaction, 3),
                                                   'late_ms': round((now - deadline) * 1e3, 3)})

    # --- the end -------------------------------------------------------------------------------
    def finish(self) -> dict[str, Any]:
        """The statistics as JSON-ready values."""
        self.stats['latency_p50_ms'] = self.latency.percentile_ms(50.0)
        self.stats['latency_p99_ms'] = self.latency.percentile_ms(99.0)
        return self.stats

    def summary(self) -> p.Stats:
        """The session's STATS datagram (N1-N9; latencies in µs, 0: none)."""
        stats = self.finish()
        return p.Stats(self.session, *(int(stats[k]) for k in STATS_FIELDS),
                       *(round(1e3 * (stats[k] or 0.0)) for k in ('latency_p50_ms', 'latency_p99_ms')))

    def close(self, end: str) -> dict[str, Any]:
        """X1-X4: STATS and BYE three times, 10 ms apart; the session is then the last closed one."""
        self.stats['end'] = end
        summary, bye = self.summary(), p.Bye(self.session, ENDS[end])
        for copy in range(self.copies):
            if copy:
                time.sleep(COPY_SPACING_S)
            self.send(summary, None)
            self.send(bye, None)
        self.last_closed = self.session
        return self.stats

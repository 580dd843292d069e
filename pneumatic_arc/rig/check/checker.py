"""The checker's sessions with the target, one after the other, and the checks that need no samples.

:func:`run_checks` is ``rig-check``: it plays the bridge's side of docs/rig_protocol.md against a
target and grades it rule by rule (:mod:`~pneumatic_arc.rig.check.catalogue`):

1. IDLE: a datagram of another version (H7);
2. a first session, never started: the handshake (H1, H3, H6), a busy target (S2), sessions it
   does not know (S4), the bridge's BYE (X3), then the datagrams of the closed session (S3);
3. IDLE again: a HELLO for each of H2's refusals, and their order;
4. the main session, started and answered (:mod:`~pneumatic_arc.rig.check.running`);
5. where asked: a silent session (S6) and a restarted target (S4 restart).

It commands the safe voltage only, and voltages within ``--valve-range`` where given; a datagram
meant to be dropped that carries voltages carries the safe flag too, so a target that wrongly takes
it holds the safe state.
"""

from __future__ import annotations

import itertools
import random
import time
from typing import Any

from pneumatic_arc.rig.check.options import CheckOptions
from pneumatic_arc.rig.check.probe import Got, Probe, raw
from pneumatic_arc.rig.check.report import Report
from pneumatic_arc.rig.link import protocol as p

ANSWER_S = 0.25
"""How long the checker waits for an answer the document says comes at once (a WELCOME, a REFUSE)."""
QUIET_S = 0.15
"""How long it listens for an answer the document says never comes."""
CLOSING_S = 0.3
"""How long it waits for the target's three STATS and BYE (X3: 20 ms of copies)."""
COPIES = 3
COPY_SPACING_S = 0.01


class Checker:
    """The checker's state across its sessions: the probe, the target's WELCOME, the sessions it used."""

    def __init__(self, options: CheckOptions, report: Report) -> None:
        self.options = options
        self.report = report
        self.probe = Probe(options.address)
        self.mode = options.mode
        self.welcome: p.Welcome | None = None
        self.last_stats: p.Stats | None = None
        """The STATS that closed the first session."""
        self._random = random.SystemRandom()
        self._used: set[int] = set()

    def close(self) -> None:
        self.probe.close()

    # --- datagrams -----------------------------------------------------------------------------
    def new_session(self) -> int:
        """S1: a random non-zero session number, never one used before."""
        while (session := self._random.randrange(1, 2**32)) in self._used:
            pass
        self._used.add(session)
        return session

    def hello(self, session: int, **change: Any) -> p.Hello:
        o = self.options
        fields: dict[str, Any] = {'session': session, 'mode': p.Mode[self.mode.upper()] if self.mode != 'auto'
                                  else p.Mode.REALTIME, 'period_ns': o.period_ns, 'watchdog_ms': o.watchdog_ms,
                                  'safe_voltage_a_v': o.safe_voltage_v, 'safe_voltage_b_v': o.safe_voltage_v}
        fields.update(change)
        return p.Hello(**fields)

    def ask(self, hello: p.Hello, probe: Probe | None = None) -> Got | None:
        """Send ``hello`` (again every 0.2 s, H1, for up to a second); the WELCOME or REFUSE of its session
        (or a REFUSE of session 0) that answers it, or None."""
        probe = probe or self.probe
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            probe.send(hello)
            stop = time.monotonic() + 0.2
            while (remaining := stop - time.monotonic()) > 0:
                got = probe.receive(remaining)
                if got is None:
                    break
                d = got.datagram
                if isinstance(d, (p.Welcome, p.Refuse)) and d.session in (hello.session, 0):
                    return got
        return None

    def quiet(self, seconds: float = QUIET_S, probe: Probe | None = None) -> list[Got]:
        """Whatever the target sends within ``seconds`` (where it should send nothing)."""
        return (probe or self.probe).collect(seconds)

    def bye(self, session: int) -> list[Got]:
        """B8: BYE 1, three copies 10 ms apart while the target has not answered; its STATS and BYEs (X3)."""
        got: list[Got] = []
        sent = 0
        end = time.monotonic() + CLOSING_S
        while time.monotonic() < end and sum(isinstance(g.datagram, p.Bye) for g in got) < COPIES:
            if sent < COPIES and not any(isinstance(g.datagram, p.Bye) for g in got):
                self.probe.send(p.Bye(session, p.ByeReason.STOPPED))
                sent += 1
            one = self.probe.receive(COPY_SPACING_S if sent < COPIES else end - time.monotonic())
            if one is not None and one.datagram.session == session:
                got.append(one)
        return got

    def refused(self, name: str, hello: p.Hello, reason: p.Refusal, what: str) -> bool:
        """``hello`` must be refused with ``reason`` carrying its session; a WELCOME is ended at once."""
        got = self.ask(hello)
        if got is None:
            self.report.failed(name, f'{what}: no answer within 1 s')
            return False
        d = got.datagram
        if isinstance(d, p.Welcome):
            self.bye(hello.session)
            self.report.failed(name, f'{what}: WELCOME, not REFUSE {int(reason)}')
            return False
        assert isinstance(d, p.Refuse)
        if d.reason != reason or d.session != hello.session:
            self.report.failed(name, f'{what}: REFUSE {int(d.reason)} of session {d.session}, not REFUSE '
                                     f'{int(reason)} of session {hello.session} ("{d.text}")')
            return False
        return True

    # --- 1. another version --------------------------------------------------------------------
    def version(self) -> None:
        """H7: a HELLO-sized datagram of versions 1 and 3 (valid CRC): REFUSE 1, session 0, this version."""
        problems = []
        for version in (1, 3):
            payload = p.Hello.LAYOUT.pack(self.new_session(), 0, self.options.period_ns, self.options.watchdog_ms,
                                          self.options.safe_voltage_v, self.options.safe_voltage_v)
            self.probe.send_raw(raw(p.Kind.HELLO, payload, sequence=self.probe.next_sequence(), version=version))
            got, _ = self.probe.first(p.Refuse, 0, ANSWER_S)
            if got is None:
                problems.append(f'version {version}: no REFUSE of session 0')
                continue
            d = got.datagram
            assert isinstance(d, p.Refuse)
            if d.reason != p.Refusal.VERSION or d.target_version < p.VERSION:
                problems.append(f'version {version}: REFUSE {int(d.reason)}, target version {d.target_version}')
        self.report.judge('H7 version', problems, 'REFUSE 1 of session 0 to versions 1 and 3' if not problems else '')

    # --- 2. a session opened and closed without START ------------------------------------------
    def first_session(self) -> bool:
        """H1, H3, H6, S2, S4, X3, S3 on a session never started; False when no session opens."""
        session = self.new_session()
        hello = self.hello(session)
        asked = time.monotonic()
        got = self.ask(hello)
        if self.mode == 'auto' and got is not None and isinstance(got.datagram, p.Refuse) \
                and got.datagram.reason == p.Refusal.MODE:
            self.mode = 'lockstep'  # the target does not run real time: check it in lockstep
            session = self.new_session()
            hello = self.hello(session)
            asked = time.monotonic()
            got = self.ask(hello)
        if self.mode == 'auto':
            self.mode = 'realtime'
        self.report.mode = self.mode
        if got is None or not isinstance(got.datagram, p.Welcome):
            refuse = got.datagram if got is not None else None
            why = (f'REFUSE {int(refuse.reason)}: "{refuse.text}"' if isinstance(refuse, p.Refuse)
                   else 'no answer within 1 s')
            self.report.failed('H1 handshake', f'HELLO ({self.mode}, {hello.period_ns} ns, {hello.watchdog_ms} ms): '
                                               f'{why}')
            return False
        welcome = got.datagram
        self.welcome = welcome
        self.report.identity = welcome.identity
        self.report.passed('H1 handshake', f'WELCOME in {(got.at - asked) * 1e3:.1f} ms')
        self.check_welcome(hello, welcome)
        self.repeated_hello(hello, got)
        self.busy(hello)
        self.unknown_sessions()
        closing = self.bye(session)
        self.last_stats = self.closing('X3 closing', closing, session, p.ByeReason.STOPPED)
        self.closed_session(session)
        return True

    def check_welcome(self, hello: p.Hello, w: p.Welcome) -> None:
        """H3, H4: what the bridge checks of a WELCOME."""
        problems = []
        if w.period_ns != hello.period_ns:
            problems.append(f'period {w.period_ns} ns, the HELLO asked for {hello.period_ns} ns')
        if w.watchdog_ms != hello.watchdog_ms:
            problems.append(f'watchdog {w.watchdog_ms} ms, the HELLO asked for {hello.watchdog_ms} ms')
        if not 0.0 <= w.min_voltage_v < w.max_voltage_v <= 10.0:
            problems.append(f'voltage range {w.min_voltage_v:g}..{w.max_voltage_v:g} V is not within 0..10 V')
        elif not w.min_voltage_v <= self.options.safe_voltage_v <= w.max_voltage_v:
            problems.append(f'voltage range {w.min_voltage_v:g}..{w.max_voltage_v:g} V leaves out the safe voltage')
        if not (w.max_pressure_pa >= 0.0 and w.max_pressure_pa < float('inf')):
            problems.append(f'max_pressure_pa {w.max_pressure_pa} is not a limit (finite, 0 for none)')
        valve_range = self.options.valve_range
        if valve_range is not None and not w.min_voltage_v <= valve_range[0] < valve_range[1] <= w.max_voltage_v:
            problems.append(f'--valve-range {valve_range[0]:g}:{valve_range[1]:g} V lies outside the target\'s '
                            f'{w.min_voltage_v:g}..{w.max_voltage_v:g} V')
        limit = f'{w.max_pressure_pa:g} Pa' if w.max_pressure_pa else 'none'
        self.report.judge('H3 welcome', problems, f'N {w.periods}, {w.min_voltage_v:g}..{w.max_voltage_v:g} V, '
                                                  f'limit {limit}, "{w.identity}"')

    def repeated_hello(self, hello: p.Hello, first: Got) -> None:
        """H6: the same WELCOME (payload) with a new sequence number."""
        got = self.ask(hello)
        if got is None or not isinstance(got.datagram, p.Welcome):
            self.report.failed('H6 repeated hello', 'no WELCOME' if got is None else f'{got.datagram.KIND.name}')
        elif got.data[12:-4] != first.data[12:-4]:
            self.report.failed('H6 repeated hello', f'another WELCOME: {got.datagram} after {first.datagram}')
        elif got.sequence == first.sequence:
            self.report.failed('H6 repeated hello', f'the same sequence number {got.sequence}')
        else:
            self.report.passed('H6 repeated hello', f'the same WELCOME, sequence {first.sequence} then {got.sequence}')

    def busy(self, hello: p.Hello) -> None:
        """S2: another session's HELLO, and this session's from another address: REFUSE 4."""
        other = self.new_session()
        ok = self.refused('S2 busy', self.hello(other), p.Refusal.BUSY, 'a HELLO of another session')
        elsewhere = Probe(self.options.address)
        try:
            got = self.ask(hello, elsewhere)
            what = 'the session\'s HELLO from another port'
            if got is None:
                self.report.failed('S2 busy', f'{what}: no answer within 1 s')
            elif not (isinstance(got.datagram, p.Refuse) and got.datagram.reason == p.Refusal.BUSY
                      and got.datagram.session == hello.session):
                self.report.failed('S2 busy', f'{what}: {got.datagram}')
            elif ok:
                self.report.passed('S2 busy', 'REFUSE 4 to both')
        finally:
            self.probe.problems += elsewhere.problems
            elsewhere.close()

    def unknown_sessions(self) -> None:
        """S4: START and COMMAND of sessions never opened: REFUSE 5 carrying them; their BYE dropped."""
        problems = []
        for datagram in (p.Start(self.new_session()),
                         p.Command(self.new_session(), 0, self.options.safe_voltage_v, self.options.safe_voltage_v,
                                   p.COMMAND_SAFE_STATE)):
            self.probe.send(datagram)
            got, _ = self.probe.first(p.Refuse, datagram.session, ANSWER_S)
            if got is None or not isinstance(got.datagram, p.Refuse) or got.datagram.reason != p.Refusal.NO_SESSION:
                problems.append(f'{datagram.KIND.name} of an unknown session: no REFUSE 5 of it')
        bye = p.Bye(self.new_session(), p.ByeReason.STOPPED)
        self.probe.send(bye)
        heard = [g for g in self.quiet() if g.datagram.session == bye.session]
        if heard:
            problems.append(f'BYE of an unknown session answered with {heard[0].datagram.KIND.name}')
        self.report.judge('S4 no such session', problems, 'REFUSE 5 to START and COMMAND, BYE dropped')

    def session_zero(self) -> None:
        """S1: HELLO, START, COMMAND and BYE of session 0, which no session is: dropped, none answered."""
        safe = self.options.safe_voltage_v
        for datagram in (self.hello(0), p.Start(0), p.Command(0, 0, safe, safe, p.COMMAND_SAFE_STATE),
                         p.Bye(0, p.ByeReason.STOPPED)):
            self.probe.send(datagram)
        heard = self.quiet()
        problems = [f'answered with {g.datagram.KIND.name} of session {g.datagram.session}' for g in heard[:1]]
        self.report.judge('S1 session 0', problems, 'HELLO, START, COMMAND and BYE of session 0 dropped')

    def closing(self, name: str, got: list[Got], session: int, reason: p.ByeReason) -> p.Stats | None:
        """X3: STATS and BYE of ``reason``, three times, 10 ms apart, the same payloads; the STATS."""
        stats = [g for g in got if isinstance(g.datagram, p.Stats)]
        byes = [g for g in got if isinstance(g.datagram, p.Bye)]
        problems = []
        if len(stats) != COPIES or len(byes) != COPIES:
            problems.append(f'{len(stats)} STATS and {len(byes)} BYE within {CLOSING_S:g} s, not {COPIES} each')
        if any(g.datagram.reason != reason for g in byes):  # type: ignore[union-attr]
            problems.append(f'BYE reasons {[int(g.datagram.reason) for g in byes]}, not {int(reason)}')  # type: ignore[union-attr]
        for copies in (stats, byes):
            if len({g.data[12:-4] for g in copies}) > 1:
                problems.append(f'the {copies[0].datagram.KIND.name} copies differ')
        spacing = [(b.at - a.at) * 1e3 for a, b in itertools.pairwise(byes)]
        if any(not 4.0 <= s <= 60.0 for s in spacing):
            problems.append(f'BYE copies {", ".join(f"{s:.1f}" for s in spacing)} ms apart, not 10 ms')
        order = [g.datagram.KIND for g in got if isinstance(g.datagram, (p.Stats, p.Bye))]
        if order and order[0] != p.Kind.STATS:
            problems.append('the first closing datagram is a BYE, not STATS')
        figure = 'STATS and BYE x3, ' + ', '.join(f'{s:.1f}' for s in spacing) + ' ms apart' if spacing else ''
        self.report.judge(name, problems, figure)
        last = stats[-1].datagram if stats else None
        return last if isinstance(last, p.Stats) else None

    def closed_session(self, session: int) -> None:
        """S3: datagrams of the session just closed are dropped without an answer."""
        safe = self.options.safe_voltage_v
        for datagram in (p.Start(session), p.Command(session, 0, safe, safe, p.COMMAND_SAFE_STATE),
                         self.hello(session)):
            self.probe.send(datagram)
        heard = [g for g in self.quiet(2 * QUIET_S) if g.datagram.session in (session, 0)]
        self.report.judge('S3 closed session', [f'answered with {g.datagram.KIND.name} {g.datagram}' for g in heard],
                          'START, COMMAND and HELLO dropped' if not heard else '')

    # --- 3. H2's refusals ------------------------------------------------------------------------
    def refusals(self) -> None:
        """H2 in IDLE: each refusal alone, then HELLOs failing two checks (refused for the first)."""
        other = p.Mode.LOCKSTEP if self.mode == 'realtime' else p.Mode.REALTIME
        runs_both = self._accepted_too('H2 mode', self.hello(self.new_session(), mode=other), p.Refusal.MODE,
                                       f'a HELLO in {other.name.lower()}', 'the target runs both modes')
        period_ns = self.options.period_ns + 1
        several_periods = self._accepted_too('H2 period', self.hello(self.new_session(), period_ns=period_ns),
                                             p.Refusal.PERIOD, f'a HELLO of {period_ns} ns',
                                             f'the target samples on {period_ns} ns too')
        wrong_watchdogs = [0, 2**32 - 1]
        if self.options.period_ns >= 2_000_000:
            wrong_watchdogs.append(self.options.period_ns // 1_000_000 - 1)  # below one period
        if all([self.refused('H2 watchdog', self.hello(self.new_session(), watchdog_ms=w), p.Refusal.WATCHDOG,
                             f'a HELLO of watchdog {w} ms') for w in wrong_watchdogs]):
            self.report.passed('H2 watchdog', f'REFUSE 6 to {", ".join(map(str, wrong_watchdogs))} ms')
        low = (self.welcome.min_voltage_v if self.welcome else 0.0) - 1.0
        if all([self.refused('H2 safe voltage', self.hello(self.new_session(), **{f'safe_voltage_{v}_v': low}),
                             p.Refusal.SAFE_VOLTAGE, f'a HELLO of safe voltage {v.upper()} {low:g} V')
                for v in 'ab']):
            self.report.passed('H2 safe voltage', f'REFUSE 7 to {low:g} V on either valve')
        self._order(other, runs_both, several_periods, low)

    def _accepted_too(self, name: str, hello: p.Hello, reason: p.Refusal, what: str, skip: str) -> bool:
        """A HELLO a target may accept when it does more than asked (another mode, another period): REFUSE
        ``reason`` passes; a WELCOME that takes what was asked is ended and the check skipped. True then."""
        got = self.ask(hello)
        if got is not None and isinstance(got.datagram, p.Welcome):
            w = got.datagram
            self.bye(hello.session)
            if w.period_ns == hello.period_ns:
                self.report.skipped(name, skip)
            else:
                self.report.failed(name, f'{what}: WELCOME of period {w.period_ns} ns')
            return True
        if got is None:
            self.report.failed(name, f'{what}: no answer within 1 s')
        elif got.datagram.reason != reason or got.datagram.session != hello.session:  # type: ignore[union-attr]
            self.report.failed(name, f'{what}: {got.datagram}, not REFUSE {int(reason)} of its session')
        else:
            self.report.passed(name, f'REFUSE {int(reason)}: "{got.datagram.text}"')  # type: ignore[union-attr]
        return False

    def _order(self, other: p.Mode, runs_both: bool, several_periods: bool, low: float) -> None:
        """H2's order: mode, period, watchdog, safe voltages: a HELLO failing two is refused for the first."""
        cases: list[tuple[dict[str, Any], p.Refusal]] = []
        period_ns = self.options.period_ns + 1
        if not runs_both:
            cases.append(({'mode': other, 'period_ns': period_ns}, p.Refusal.MODE))
        if not several_periods:
            cases.append(({'period_ns': period_ns, 'watchdog_ms': 0}, p.Refusal.PERIOD))
        cases.append(({'watchdog_ms': 0, 'safe_voltage_a_v': low}, p.Refusal.WATCHDOG))
        results = [self.refused('H2 order', self.hello(self.new_session(), **change), reason,
                                f'a HELLO wrong in {" and ".join(change)}') for change, reason in cases]
        if all(results):
            self.report.passed('H2 order', f'{len(cases)} HELLOs, each refused for its first failing check')

    # --- 5. a silent session, a restarted target ----------------------------------------------------
    def session_timeout(self) -> None:
        """S6: a session the bridge says nothing more in ends with STATS and BYE 2, no sooner than 2 s."""
        wait = self.options.session_timeout_s
        if not wait:
            return
        session = self.new_session()
        got = self.ask(self.hello(session))
        if got is None or not isinstance(got.datagram, p.Welcome):
            self.report.failed('S6 session timeout', 'the session did not open')
            return
        heard = self.probe.sent_at  # the target heard the HELLO's last copy no sooner than this (S6 counts from it)
        bye, others = self.probe.first(p.Bye, session, wait + 1.0)
        if bye is None:
            self.report.failed('S6 session timeout', f'no BYE within {wait + 1.0:g} s of silence')
            return
        closing = [g for g in others if g.datagram.session == session] + [bye, *self.quiet(0.05)]
        after = bye.at - heard
        assert isinstance(bye.datagram, p.Bye)
        problems = [] if after >= 2.0 else [f'ended after {after:.2f} s, sooner than 2 s']
        if bye.datagram.reason != p.ByeReason.ERROR:
            problems.append(f'BYE {int(bye.datagram.reason)}, not 2')
        if not any(isinstance(g.datagram, p.Stats) for g in closing):
            problems.append('no STATS before the BYE')
        self.report.judge('S6 session timeout', problems, f'BYE 2 after {after:.2f} s of silence')

"""The main session's phases, in the order the checker runs them; each sends what its checks need.

Real time: sample 0 and its re-sends, ``--timing-s`` of samples answered at once (a START in the
middle), the malformed datagrams, the stale commands, two commands before a tick, the safe flag,
the watchdog and its recovery, ``--valve-range`` voltages, the end. Lockstep: the same without the
timing and the watchdog, with a late answer (L3, L5) instead. The judgement of what came back is
:mod:`~pneumatic_arc.rig.check.judge`'s.
"""

from __future__ import annotations

import functools
import math
import time

from pneumatic_arc.rig.check.checker import Checker
from pneumatic_arc.rig.check.probe import Got, raw, with_crc
from pneumatic_arc.rig.check.running import Run
from pneumatic_arc.rig.link import protocol as p

SAMPLE_0_S = 0.13
"""Sample 0 is left unanswered this long: two re-sends are due (R1, every 50 ms)."""
NEWEST_TRIALS = 8
AFTER_PHASES_S = 1.5
"""Real time: the phases after the timing take about this long (the watchdog's silence the most)."""


def main_session(checker: Checker) -> Run | None:
    """Open, start and run the main session; the run (None when it did not open)."""
    session = checker.new_session()
    got = checker.ask(checker.hello(session))
    if got is None or not isinstance(got.datagram, p.Welcome):
        checker.report.failed('R1 sample 0', 'the session to start did not open: the target does not serve a '
                                             'second session (X4: a target is IDLE again after one)')
        return None
    run = Run(checker, session, got.datagram)
    run.command(0)  # C2: before START no sample is sent, so this is stale
    run.probe.send(p.Start(session))
    if run.next_sample(1.0) is None:
        checker.report.failed('R1 sample 0', 'no sample 0 within 1 s of START')
        return run
    run.linger(SAMPLE_0_S)
    run.command(0)
    if run.lockstep:
        lockstep(run)
    else:
        realtime(run)
    end(run)
    return run


def realtime(run: Run) -> None:
    timing_s = run.options.timing_s
    if run.welcome.periods:
        timing_s = max(0.5, min(timing_s, run.welcome.periods * run.period_ns * 1e-9 - AFTER_PHASES_S))
    start_again(run, timing_s)
    malformed(run)
    stale(run)
    newest(run)
    safe_flag(run)
    watchdog(run)
    voltages(run)


def lockstep(run: Run) -> None:
    first, _ = run.answered(100)
    run.probe.send(p.Start(run.session))  # S7: ignored while running
    run.start_again_at = time.monotonic()
    run.windows['start'] = (run.newest, run.newest)
    run.answered(100)
    run.windows['next'] = (first, run.newest)
    late = max(SAMPLE_0_S, run.options.watchdog_s + 0.03)
    waiting = run.next_sample()
    if waiting is not None:
        run.windows['late'] = (waiting.datagram.index, waiting.datagram.index)  # type: ignore[union-attr]
        run.linger(late)
        run.command(waiting.datagram.index)  # type: ignore[union-attr]
    run.answered(20)
    malformed(run)
    stale(run)
    safe_flag(run)
    voltages(run)


def start_again(run: Run, seconds: float) -> None:
    """The timing window: every sample answered at once; in its middle a START (S7)."""
    first = run.newest + 1
    middle = time.monotonic() + seconds / 2

    def each(got: Got) -> None:
        run.answer(got)
        if 'start' not in run.windows and time.monotonic() >= middle:
            run.probe.send(p.Start(run.session))
            run.start_again_at = time.monotonic()
            run.windows['start'] = (got.datagram.index, got.datagram.index)  # type: ignore[union-attr]

    run.drive(each, seconds=seconds)
    run.windows['timing'] = (first, run.newest)


def malformed(run: Run) -> None:
    """F1-F9: each datagram built for the newest sample; the target must drop it (and count it, N6)."""
    s, safe = run.session, run.safe
    probe = run.probe

    def command(k: int, *, flags: int = 0) -> bytes:
        return p.Command.LAYOUT.pack(s, k, safe, safe, flags)

    def seq() -> int:
        return probe.next_sequence()

    def bad(data: bytes) -> None:
        run.send_bad(data)

    def flipped(k: int, *, offset: int, bit: int) -> None:
        data = bytearray(p.encode(p.Command(s, k, safe, safe, 0), seq()))
        data[offset] ^= 1 << bit
        bad(bytes(data))

    run.trial('F1 short', 'the first 15 bytes of a COMMAND',
              lambda k: bad(p.encode(p.Command(s, k, safe, safe, 0), seq())[:15]), command=False)
    run.trial('F2 magic', "a COMMAND starting 'PARX'",
              lambda k: bad(raw(p.Kind.COMMAND, command(k), sequence=seq(), magic=b'PARX')))
    run.trial('F3 checksum', 'a COMMAND whose CRC-32 is off by one bit',
              lambda k: bad(raw(p.Kind.COMMAND, command(k), sequence=seq(), crc_xor=1)))
    for offset, bit, where in ((20, 0, "valve A's lowest bit"), (36, 0, 'the safe flag'), (38, 3, 'a pad byte'),
                               (8, 5, 'the sequence number'), (41, 7, 'the CRC')):
        run.trial('F3 bit flips', f'a COMMAND with {where} flipped', functools.partial(flipped, offset=offset,
                                                                                          bit=bit),
                  safe_flag=offset == 36)
    run.trial('F4 version', 'a COMMAND of version 3',
              lambda k: bad(raw(p.Kind.COMMAND, command(k), sequence=seq(), version=3)))
    run.trial('F5 type', 'type 9 with a COMMAND payload and a valid CRC',
              lambda k: bad(raw(9, command(k), sequence=seq())), command=False)
    run.trial('F6 size', 'a COMMAND 4 bytes longer, valid CRC',
              lambda k: bad(with_crc(p.encode(p.Command(s, k, safe, safe, 0), seq())[:-4] + bytes(4))))
    run.trial('F7 flags', 'a COMMAND with header flags 1',
              lambda k: bad(raw(p.Kind.COMMAND, command(k), sequence=seq(), flags=1)))
    run.trial('F8 codes', 'a COMMAND with flag bit 1',
              lambda k: bad(raw(p.Kind.COMMAND, command(k, flags=2), sequence=seq())))
    run.trial('F8 codes', 'a BYE of reason 3',
              lambda k: bad(raw(p.Kind.BYE, p.Bye.LAYOUT.pack(s, 3), sequence=seq())), command=False)
    run.trial('F8 codes', 'a HELLO of mode 2',
              lambda k: bad(raw(p.Kind.HELLO, p.Hello.LAYOUT.pack(s, 2, run.period_ns, run.options.watchdog_ms,
                                                                    safe, safe), sequence=seq())), command=False)
    sample = p.Sample(s, 0, 0, 1e5, 1e5, 1e5, 0.0, 0.0, 0, -1, safe, safe)
    run.trial('F9 direction', 'a SAMPLE', lambda k: bad(p.encode(sample, seq())), command=False)
    welcome = p.Welcome(s, run.period_ns, run.options.watchdog_ms, 0, 0.0, 10.0, 0.0, 'rig-check')
    run.trial('F9 direction', 'a WELCOME', lambda k: bad(p.encode(welcome, seq())), command=False)


def stale(run: Run) -> None:
    """C2-C4: stale commands, each sent where only its own rule makes it stale."""
    w = run.welcome

    def duplicate(k: int) -> None:
        run.command(k)
        run.command(k)  # a new datagram, the same payload: C3

    run.trial('C3 duplicate', 'a valid COMMAND sent twice', duplicate, command=False)
    future = run.trial('C2 future', 'a COMMAND answering a sample 5 ahead', lambda k: run.command(k + 5))
    if future is not None:
        future.command = future.index + 5
    if run.lockstep:
        older_trial = run.trial('C3 older', 'a COMMAND answering the sample before the waiting one',
                                lambda k: run.command(k - 1))
        if older_trial is not None:
            older_trial.command = older_trial.index - 1
    older = None if run.lockstep else run.next_sample()  # left unanswered: only the older command can report it
    if older is not None:
        run.answered(2)
        k_old = older.datagram.index  # type: ignore[union-attr]
        run.trial('C3 older', 'a COMMAND answering an older sample than the newest valid one',
                  lambda k: (run.command(k), run.command(k_old)))
        run.trials[-1].command = k_old
    beyond = ((math.nan, run.safe), (run.safe, math.nan), (w.max_voltage_v + 1.0, run.safe),
              (run.safe, w.min_voltage_v - 1.0))
    for u_a, u_b in beyond:
        run.trial('C4 out of range', f'a COMMAND of {u_a:g} / {u_b:g} V with the safe flag',
                  functools.partial(safe_command, run, valve_a_v=u_a, valve_b_v=u_b), safe_flag=True)


def safe_command(run: Run, k: int, *, valve_a_v: float, valve_b_v: float) -> None:
    """A COMMAND answering sample k with these voltages and the safe flag."""
    run.command(k, valve_a_v, valve_b_v, safe=True)


def newest(run: Run) -> None:
    """C3 with R3: two valid commands before a tick (the older sample's answer first): the newer counts."""
    for _ in range(NEWEST_TRIALS):
        first = run.next_sample()
        second = run.next_sample()
        if first is None or second is None:
            return
        k = first.datagram.index  # type: ignore[union-attr]
        run.command(k)
        run.command(second.datagram.index)  # type: ignore[union-attr]
        run.windows.setdefault('newest', (k, k))
        run.windows[f'newest {k}'] = (k, second.datagram.index)  # type: ignore[union-attr]
    run.answered(3)


def safe_flag(run: Run) -> None:
    """C5: valid commands with the safe flag, for longer than the watchdog (real time) or 20 samples."""
    samples = 20 if run.lockstep else round(run.options.watchdog_s * 1e9 / run.period_ns) + 20
    answered: list[int] = []

    def each(got: Got) -> None:
        answered.append(got.datagram.index)  # type: ignore[union-attr]
        run.command(answered[-1], safe=True)

    run.drive(each, samples=samples)
    if answered:
        run.windows['safe flag'] = (answered[0], answered[-1])
    run.answered(5)


def watchdog(run: Run) -> None:
    """W1-W4: silence from a valid command on, until the safe state has held a while; then commands again."""
    last = run.next_sample()
    if last is None:
        return
    k = last.datagram.index  # type: ignore[union-attr]
    run.command(k)
    silent_s = run.options.watchdog_s + 0.03
    run.linger(silent_s)
    first = run.next_sample()
    if first is None:
        return
    run.answer(first)
    run.windows['watchdog'] = (k, first.datagram.index)  # type: ignore[union-attr]
    run.answered(15)


def voltages(run: Run) -> None:
    """R7: with ``--valve-range``, commands across it (both valves, other voltages each)."""
    valve_range = run.options.valve_range
    if valve_range is None:
        return
    lo, hi = valve_range
    steps = [lo + (hi - lo) * i / 7 for i in range(8)]
    first = run.newest + 1
    count = [0]

    def each(got: Got) -> None:
        i = count[0]
        count[0] += 1
        run.command(got.datagram.index, steps[i % 8], steps[(i + 3) % 8])  # type: ignore[union-attr]

    run.drive(each, samples=40)
    run.windows['voltages'] = (first, run.newest)
    run.answered(3)  # the safe voltage again


def end(run: Run) -> None:
    """The end: a session of N periods run to its end when that is soon (R6), else the bridge's BYE (S5)."""
    n = run.welcome.periods
    if not run.over and n:
        remaining = n - run.newest
        rate = run.rate_per_s()
        if remaining / rate <= run.options.end_wait_s:
            run.windows['end'] = (run.newest, n - 1)
            run.drive(run.answer, seconds=remaining / rate * 2 + 2.0)
            run.collect_closing()
            return
    if not run.over:
        run.windows['bye'] = (run.newest, run.newest)
        run.bye()

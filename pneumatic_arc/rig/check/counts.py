"""The target's STATS against what the run shows (N1-N9), and how the session ended (R6, L4, X1, X3)."""

from __future__ import annotations

import itertools

import numpy as np

from pneumatic_arc.rig.check.judge import indices
from pneumatic_arc.rig.check.report import Report
from pneumatic_arc.rig.check.running import Run
from pneumatic_arc.rig.link import protocol as p

OWN_SHARE = 0.5
"""N9: the target's p50 (plus its 10 µs bin) is at least this share of the checker's own p50 from a sample's
arrival to its answer, which lies inside the target's latency; a share, not all of it, because a sender's
clock read after its send can come after the receiver has woken (tens of µs on a virtual machine)."""


def last_stats(run: Run) -> p.Stats | None:
    stats = [g.datagram for g in run.closing if isinstance(g.datagram, p.Stats)]
    last = stats[-1] if stats else None
    return last if isinstance(last, p.Stats) else None


def expected(run: Run, periods: int) -> tuple[dict[str, int], int]:
    """What the STATS of the run should say, from its samples and the checker's datagrams; and how many of the
    missed periods (N3) the samples cannot decide.

    N3 from the samples: a tick had a new valid command since the sample before it exactly when the newest
    valid command changed between the two ticks, which the applied index of the samples shows (C3: a valid
    command answers a newer sample than the one before it). Where a sample reports the safe state (-1) it
    cannot tell: such a period counts as missed when the checker sent no valid command since the sample
    before, else it is undecided. A target that reports a period's command one sample later (R3) shifts
    the count by one at the end: one more is undecided."""
    received = indices(run, 0, periods)
    safe = trips = overruns = missed = undecided = 0
    in_watchdog = False
    valid_at = sorted(s.at for s in run.sent if s.valid)
    for previous, i in itertools.pairwise(received):
        s, before = run.sample(i), run.sample(previous)
        gap = i - previous
        safe += gap if s.status & p.STATUS_SAFE_STATE else 0
        watchdog = bool(s.status & p.STATUS_WATCHDOG)
        trips += watchdog and not in_watchdog
        in_watchdog = watchdog
        if s.status & p.STATUS_OVERRUN:
            overruns += gap - 1
        missed += gap - 1
        if s.applied_index >= 0 and before.applied_index >= 0:
            missed += s.applied_index == before.applied_index
        elif np.searchsorted(valid_at, run.samples[i].at) == np.searchsorted(valid_at, run.samples[previous].at):
            missed += 1  # nothing valid was sent between the two samples
        else:
            undecided += 1
    counts = {'periods': periods, 'commands_applied': run.valid, 'missed_periods': 0 if run.lockstep else missed,
              'safe_state_periods': safe, 'watchdog_trips': trips, 'bad_datagrams': run.bad,
              'stale_commands': run.stale, 'overruns': overruns}
    return counts, 0 if run.lockstep else undecided + 1


def counts(run: Run, report: Report, first_stats: p.Stats | None) -> None:
    """N1-N8: each count of the last STATS copy against the run (N3 within :data:`MISSED_TOLERANCE`)."""
    stats = last_stats(run)
    problems = []
    if first_stats is not None and any(getattr(first_stats, f) for f in expected(run, 0)[0] if f != 'periods'):
        problems.append(f'the session never started counts something: {first_stats}')
    if stats is None:
        report.failed('N counts', 'no STATS at the end of the session')
        return
    natural = run.ended is not None and run.ended.reason == p.ByeReason.FINISHED
    periods = run.welcome.periods if natural else run.newest
    want, undecided = expected(run, periods)
    tail = periods - 1 - run.newest if natural else 0
    if tail > 0:  # the last tick overran past the end (R4, R6): the periods it skipped are no sample's
        want['overruns'] += tail
        want['missed_periods'] += tail
    late = sum(s.valid and s.answers == run.newest for s in run.sent) if natural else 0
    for name, value in want.items():
        got = getattr(stats, name)
        if name == 'missed_periods':
            if not value <= got <= value + undecided:
                problems.append(f'{name} {got}, the samples show {value} to {value + undecided}')
        elif name == 'commands_applied' and late:
            if not value - late <= got <= value:  # an answer to the last sample may come after the session's end
                problems.append(f'{name} {got}, the run shows {value - late} to {value}')
        elif got != value:
            problems.append(f'{name} {got}, the run shows {value}')
    figure = ', '.join(f'{name} {getattr(stats, name)}' for name in want)
    report.judge('N counts', problems, figure)
    latency(run, report, stats)


def latency(run: Run, report: Report, stats: p.Stats) -> None:
    """N9: p50 and p99 given when commands were applied, ordered, and not below the checker's own answer time."""
    own = [(s.at - run.samples[s.answers].at) * 1e6 for s in run.sent if s.valid and s.answers in run.samples]
    problems = []
    if stats.commands_applied and (stats.latency_p50_us <= 0 or stats.latency_p99_us <= 0):
        problems.append(f'p50 {stats.latency_p50_us} / p99 {stats.latency_p99_us} µs with '
                        f'{stats.commands_applied} commands applied')
    if stats.latency_p50_us > stats.latency_p99_us:
        problems.append(f'p50 {stats.latency_p50_us} µs above p99 {stats.latency_p99_us} µs')
    if own and stats.latency_p50_us and stats.latency_p50_us + 10 < OWN_SHARE * float(np.percentile(own, 50)):
        problems.append(f'p50 {stats.latency_p50_us} µs, below half the checker\'s own answer time '
                        f'{np.percentile(own, 50):.0f} µs: the target times something else')
    ours = f', the checker answered in p50 {np.percentile(own, 50):.0f} µs' if own else ''
    report.judge('N9 latency', problems, f'p50 {stats.latency_p50_us} / p99 {stats.latency_p99_us} µs{ours}')


def end(run: Run, report: Report) -> None:
    """R6, L4: a session of N periods ends at tick N with STATS and BYE 0 (X3), samples 0..N - 1, no sample N."""
    n = run.welcome.periods
    if not n:
        report.skipped('R6 end', 'the target runs until the bridge\'s BYE (WELCOME periods 0)')
        return
    if 'end' not in run.windows:
        report.skipped('R6 end', f'{n} periods take {n * run.period_ns * 1e-9:.0f} s, more than --end-wait-s '
                                 f'{run.options.end_wait_s:g}')
        return
    stats = last_stats(run)
    problems = []
    if run.ended is None or run.ended.reason != p.ByeReason.FINISHED:
        problems.append(f'ended with {run.ended}, not BYE 0' if run.ended else 'no BYE 0')
    if run.newest > n - 1 or (run.newest < n - 1 and (run.lockstep or stats is None or not stats.overruns)):
        problems.append(f'the last sample is {run.newest}, not {n - 1}' + ('' if run.newest > n - 1 else
                                                                            ' (and no overrun skipped the rest)'))
    if stats is not None and stats.periods != n:
        problems.append(f'STATS periods {stats.periods}, not {n}')
    report.judge('R6 end', problems, f'samples 0..{run.newest}, BYE {int(run.ended.reason) if run.ended else "-"}')

"""The judgement of a run: what the target's samples and closing datagrams show, rule by rule.

Everything here reads what :class:`~pneumatic_arc.rig.check.running.Run` recorded; nothing is sent.
Times are the target's own (``target_time_ns`` since its epoch) where a rule is about the target's
clock, and the checker's monotonic clock where it is about the link (re-send intervals, BYE copies).
"""

from __future__ import annotations

import itertools

import numpy as np

from pneumatic_arc.rig.check.report import Report
from pneumatic_arc.rig.check.running import Run
from pneumatic_arc.rig.link import protocol as p

KNOWN_BITS = p.STATUS_SAFE_STATE | p.STATUS_VENTING | p.STATUS_SENSOR_FAULT | p.STATUS_OVERRUN | p.STATUS_WATCHDOG
"""The status bits a target may set (bit 1, the interlock, is the bridge's)."""
WATCHDOG_BITS = p.STATUS_SAFE_STATE | p.STATUS_WATCHDOG
RESEND_RANGE_MS = (35.0, 80.0)
"""Re-sends every 50 ms (R1, L3), as the checker sees them arrive on a loaded host."""


def ms(ns: float) -> float:
    return ns * 1e-6


def indices(run: Run, first: int = 0, last: int | None = None) -> list[int]:
    """The sample indices the run received within first..last, in order."""
    last = run.newest if last is None else last
    return sorted(i for i in run.samples if first <= i <= last)


def sample_0(run: Run, report: Report) -> None:
    """R1, L1: sample 0's fields, and its copies while unanswered."""
    copies = run.copies.get(0, [])
    if not copies:
        return
    s0 = copies[0].datagram
    assert isinstance(s0, p.Sample)
    problems = []
    if (s0.target_time_ns, s0.status & ~p.STATUS_SENSOR_FAULT, s0.applied_index) != (0, 0, -1):
        problems.append(f'time {s0.target_time_ns} ns, status {s0.status}, applied {s0.applied_index}: not 0, 0 (or '
                        'the sensor fault alone), -1')
    if (s0.applied_valve_a_v, s0.applied_valve_b_v) != (run.safe, run.safe):
        problems.append(f'applied {s0.applied_valve_a_v:g} / {s0.applied_valve_b_v:g} V, not the safe voltages')
    problems += resends(copies, 'sample 0')
    spacing = [(b.at - a.at) * 1e3 for a, b in itertools.pairwise(copies)]
    report.judge('R1 sample 0', problems, f'{len(copies)} copies, ' + ', '.join(f'{s:.1f}' for s in spacing) +
                 ' ms apart')


def resends(copies: list, what: str, *, least: int = 2) -> list[str]:
    """Copies of a waiting sample: at least ``least``, every 50 ms, the same payload, new sequence numbers."""
    problems = []
    if len(copies) < least:
        problems.append(f'{what}: {len(copies)} copies while unanswered, not re-sent every 50 ms')
    spacing = [(b.at - a.at) * 1e3 for a, b in itertools.pairwise(copies)]
    lo, hi = RESEND_RANGE_MS
    if any(not lo <= s <= hi for s in spacing[:3]):
        problems.append(f'{what}: copies {", ".join(f"{s:.1f}" for s in spacing[:3])} ms apart, not 50 ms')
    if len({g.data[12:-4] for g in copies}) > 1:
        problems.append(f'{what}: the copies differ (R1, L3: the same payload)')
    if len({g.sequence for g in copies}) < len(copies):
        problems.append(f'{what}: copies with the same sequence number')
    return problems


def timing(run: Run, report: Report) -> None:
    """R4, R5 over the whole run; the timing window's period, lateness and overruns as its figures."""
    period = run.period_ns
    problems = []
    for i in indices(run, 1):
        s = run.sample(i)
        if s.target_time_ns < i * period:
            problems.append(f'sample {i} at {s.target_time_ns} ns, before {i} periods (R5)')
        elif s.target_time_ns >= (i + 1) * period and not s.status & p.STATUS_OVERRUN:
            problems.append(f'sample {i} at {s.target_time_ns} ns, past period {i} without the overrun bit (R5)')
    first, last = run.windows.get('timing', (1, run.newest))
    window = indices(run, max(first, 1), last)
    times = {i: run.sample(i).target_time_ns for i in window}
    steps = np.array([times[i + 1] - times[i] for i in window if i + 1 in times], dtype=float)
    if steps.size < 10:
        report.failed('R5 timing', f'{steps.size} consecutive samples in the timing window', '')
        return
    late = np.array([times[i] - i * period for i in window], dtype=float)
    arrivals = np.diff([run.samples[i].at for i in window]) * 1e3
    overruns = sum(run.sample(i).status & p.STATUS_OVERRUN and 1 for i in window)
    p50 = float(np.percentile(steps, 50))
    # the clock's period: the slope of the samples' times over their indices (an overrun moves one sample, not it)
    clock = (times[window[-1]] - times[window[0]]) / (window[-1] - window[0])
    if abs(clock - period) > 0.01 * period:
        problems.append(f'the clock runs at {ms(clock):.4f} ms a period, not the {ms(period):g} ms the HELLO asked for')
    span = ms(times[window[-1]] - times[window[0]]) * 1e-3
    report.judge('R5 timing', problems, (
        f'{span:.1f} s, clock {ms(clock):.4f} ms: period p50 {ms(p50):.3f} / p99 '
        f'{ms(np.percentile(steps, 99)):.3f} / max {ms(steps.max()):.3f} ms; lateness p50 '
        f'{ms(np.percentile(late, 50)):.3f} / p99 '
        f'{ms(np.percentile(late, 99)):.3f} / max {ms(late.max()):.3f} ms; {overruns} overrun ticks; arrival '
        f'p99 {np.percentile(arrivals, 99):.3f} / max {arrivals.max():.3f} ms'))


def applied(run: Run, report: Report) -> None:
    """R7: a sample reports the command of the period before it, an earlier sample, never going back, with the
    voltages that command carried (the safe voltages for the safe state)."""
    sent = {s.answers: s for s in run.sent if s.valid}
    problems = []
    newest = -1
    for i in indices(run, 1):
        s = run.sample(i)
        if s.status & p.STATUS_VENTING:
            continue
        if s.applied_index >= i or s.applied_index < -1:
            problems.append(f'sample {i} reports applied {s.applied_index}, not an earlier sample')
            continue
        if s.applied_index == -1:
            expect = (run.safe, run.safe)
        elif s.applied_index in sent:
            c = sent[s.applied_index]
            expect = (c.valve_a_v, c.valve_b_v)
            if s.applied_index < newest:
                problems.append(f'sample {i} reports applied {s.applied_index} after {newest} (an older command)')
            newest = max(newest, s.applied_index)
        else:
            problems.append(f'sample {i} reports applied {s.applied_index}, which no valid command answered')
            continue
        if (s.applied_valve_a_v, s.applied_valve_b_v) != expect:
            problems.append(f'sample {i}: applied {s.applied_valve_a_v:g} / {s.applied_valve_b_v:g} V, the command '
                            f'was {expect[0]:g} / {expect[1]:g} V')
    report.judge('R7 applied', problems, f'{len(indices(run, 1))} samples')


def status(run: Run, report: Report) -> None:
    """The status bits: only the target's, none on sample 0, bit 5 only with bit 0, bit 4 exactly at a gap."""
    problems = []
    previous = None
    for i in indices(run):
        s = run.sample(i)
        if s.status & ~KNOWN_BITS:
            problems.append(f'sample {i}: status {s.status:#x} sets bits a target does not send')
        if i == 0 and s.status & ~p.STATUS_SENSOR_FAULT:
            problems.append(f'sample 0: status {s.status:#x}, not 0 (or the sensor fault alone, R1)')
        if s.status & p.STATUS_WATCHDOG and not s.status & p.STATUS_SAFE_STATE:
            problems.append(f'sample {i}: the watchdog bit without the safe-state bit')
        if previous is not None and i > 0:
            gap = i - previous > 1
            if gap != bool(s.status & p.STATUS_OVERRUN) and not run.lockstep:
                problems.append(f'sample {i} after {previous}: ' + ('a skipped index without the overrun bit (or the '
                                'link lost a sample)' if gap else 'the overrun bit without a skipped index'))
            if run.lockstep and s.status & p.STATUS_OVERRUN:
                problems.append(f'sample {i}: the overrun bit in lockstep (L5)')
        previous = i
    report.judge('SAMPLE status', problems, f'{len(run.samples)} samples')

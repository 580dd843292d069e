"""The judgement of a run, continued: the phases' own checks (lockstep, trials, the newest command, the safe
flag, the watchdog, voltages), the target's counts and the end of the session."""

from __future__ import annotations

from collections import defaultdict

import numpy as np

from pneumatic_arc.rig.check.judge import WATCHDOG_BITS, indices, ms, resends
from pneumatic_arc.rig.check.report import Report
from pneumatic_arc.rig.check.running import Run, Trial
from pneumatic_arc.rig.link import protocol as p

NEWEST_RACES = 1
"""Of the newest-command trials, this many may show the older command applied (a tick fell between the two)."""
HELD_BETWEEN = 0.1
"""A newest-command trial whose two commands went out more than this many periods apart (the host held the
checker between them) may show the older applied without counting as a race."""


def lockstep(run: Run, report: Report) -> None:
    """L2 (each answer brings the next sample at once, time (k + 1) P, applied k), L3 and L5."""
    sent = {s.answers: s for s in run.sent if s.valid}
    problems, delays = [], []
    for i in indices(run, 1):
        s = run.sample(i)
        if s.target_time_ns != i * run.period_ns:
            problems.append(f'sample {i} at {s.target_time_ns} ns, not {i} periods (L2)')
        answer = sent.get(i - 1)
        if answer is None:
            continue  # the sample came on a command the target should not have taken: the trials say so
        expect = -1 if answer.safe else i - 1
        if s.applied_index != expect:
            problems.append(f'sample {i} reports applied {s.applied_index}, not {expect}')
        delays.append((run.samples[i].at - answer.at) * 1e3)
    figure = ''
    if delays:
        figure = f'{len(delays)} answers: next sample after p50 {np.percentile(delays, 50):.3f} / max ' \
                 f'{max(delays):.3f} ms'
    report.judge('L2 next sample', problems, figure)
    first, _ = run.windows.get('late', (-1, -1))
    if first < 0:
        return
    report.judge('L3 re-send', resends(run.copies.get(first, []), f'sample {first}', least=3),
                 f'sample {first} sent {len(run.copies.get(first, []))} times while unanswered')
    nxt = run.samples.get(first + 1)
    late = run.copies[first][-1].at - run.copies[first][0].at if run.copies.get(first) else 0.0
    if nxt is None:
        report.failed('L5 no watchdog', f'no sample {first + 1} after the late answer')
        return
    after = nxt.datagram
    assert isinstance(after, p.Sample)
    problems = []
    if after.status & WATCHDOG_BITS or after.applied_index != first:
        problems.append(f'sample {first + 1}: status {after.status:#x}, applied {after.applied_index} '
                        f'(not 0, {first})')
    report.judge('L5 no watchdog', problems, f'an answer {late * 1e3:.0f} ms late taken as any other')


def trials(run: Run, report: Report) -> None:
    """The datagrams the target had to drop (F) or take as stale (C): none acted on, none answered (F4: REFUSE 1)."""
    problems: dict[str, list[str]] = defaultdict(list)
    for t in run.trials:
        what = f'{t.what} (sample {t.index})'
        expected = t.name == 'F4 version'
        answered = run.answers_to(t)
        refusals = [g for g in answered if isinstance(g.datagram, p.Refuse) and g.datagram.session == 0
                    and g.datagram.reason == p.Refusal.VERSION]
        others = [g for g in answered if g not in refusals or not expected]
        if expected and not refusals:
            problems[t.name].append(f'{what}: no REFUSE 1 of session 0')
        if others:
            problems[t.name].append(f'{what}: answered with {others[0].datagram.KIND.name}')
        if any(isinstance(g.datagram, p.Bye) for g in answered):
            problems[t.name].append(f'{what}: the target ended the session')
        if t.command is not None and taken(run, t):
            problems[t.name].append(f'{what}: acted on')
        if not any(i > t.index for i in run.samples) and not run.ended:
            problems[t.name].append(f'{what}: no sample after it')
    for name in dict.fromkeys(t.name for t in run.trials):
        count = sum(t.name == name for t in run.trials)
        report.judge(name, problems[name], f'{count} sent, none acted on' if not problems[name] else '')


def taken(run: Run, t: Trial) -> bool:
    """Whether the target acted on the trial's COMMAND: lockstep, it moved on it; real time, one of the next five
    samples (counted from the newest that had come when it was sent) reports it applied (no valid command answers
    that sample before then), or, where it carried the safe flag, the safe state without the watchdog bit."""
    if run.lockstep:
        return t.taken
    base = max(t.index, run.arrived_before(t.sent_at))  # the checker sent it late: samples had come meanwhile
    for i in indices(run, t.index + 1, base + 5):
        s = run.sample(i)
        if s.applied_index == t.command:
            return True
        if t.safe_flag and i <= base + 3 and s.status & p.STATUS_SAFE_STATE and not s.status & p.STATUS_WATCHDOG:
            return True
    return False


def newest(run: Run, report: Report) -> None:
    """C3 with R3: of two valid commands before a tick the newer is the period's; the older never (a tick
    between the two excepted, :data:`NEWEST_RACES`, and any trial whose two commands the host held apart,
    :data:`HELD_BETWEEN`). A trial whose next samples an overrun skipped is not judged."""
    pairs = [w for name, w in run.windows.items() if name.startswith('newest ')]
    if not pairs:
        return
    problems, races, judged = [], 0, 0
    for older, newer in pairs:
        base = run.behind(newer)  # a checker that sent them late: samples after ``newer`` had come meanwhile
        window = indices(run, base + 1, base + 3)
        if window != list(range(base + 1, base + 4)):
            continue  # an overrun skipped a sample that would have shown it
        judged += 1
        if newer not in [run.sample(i).applied_index for i in window]:
            problems.append(f'commands answering {older} and {newer}: {newer} not applied within 3 samples of '
                            f'sample {base}')
        first, second = run.sent_at(older), run.sent_at(newer)
        held = first is not None and second is not None and second - first > HELD_BETWEEN * run.period_ns * 1e-9
        if older in [run.sample(i).applied_index for i in indices(run, older + 1, base + 3)] and not held:
            races += 1  # a tick between two commands sent back to back
    if races > NEWEST_RACES:
        problems.append(f'the older command was applied in {races} of {judged} trials')
    if not judged:
        problems.append(f'none of {len(pairs)} trials could be judged: an overrun skipped samples in each')
    report.judge('C3 newest', problems, f'{judged} trials judged, the older applied in {races}')


def safe_flag(run: Run, report: Report) -> None:
    """C5: the safe state without the watchdog bit, applied -1, the safe voltages; no trip meanwhile."""
    if 'safe flag' not in run.windows:
        return
    first, last = run.windows['safe flag']
    lag = 1 if run.lockstep else 3
    problems = []
    for i in indices(run, run.behind(first) + lag, last + (1 if run.lockstep else 0)):
        s = run.sample(i)
        if s.status & p.STATUS_VENTING:
            continue
        if not s.status & p.STATUS_SAFE_STATE or s.status & p.STATUS_WATCHDOG or s.applied_index != -1 or (
                s.applied_valve_a_v, s.applied_valve_b_v) != (run.safe, run.safe):
            problems.append(f'sample {i}: status {s.status:#x}, applied {s.applied_index}, '
                            f'{s.applied_valve_a_v:g} / {s.applied_valve_b_v:g} V')
    if not run.lockstep and any(run.sample(i).status & p.STATUS_WATCHDOG for i in indices(run, first, last + 3)):
        problems.append('the watchdog tripped while valid commands with the safe flag came')
    span = ms((last - first) * run.period_ns)
    report.judge('C5 safe flag', problems, f'{last - first + 1} commands' + ('' if run.lockstep else f' over '
                                                                              f'{span:.0f} ms'))


def watchdog(run: Run, report: Report) -> None:
    """W1, W2, W4: from the last valid command (answering sample k) the checker is silent; the safe state with
    bits 0 and 5 starts at the first tick W after the command's acceptance, no later than W + P after it, and
    holds while the silence lasts. W3: the next valid command is the period's again."""
    if 'watchdog' not in run.windows:
        return
    k, m = run.windows['watchdog']
    period, w_ns = run.period_ns, run.options.watchdog_ms * 1_000_000
    tripped = [i for i in indices(run, k + 1, m) if run.sample(i).status & p.STATUS_WATCHDOG]
    if not tripped:
        report.failed('W1 watchdog', f'no sample from {k + 1} to {m} shows the watchdog\'s safe state '
                                     f'({ms((m - k) * period):.0f} ms without a command, watchdog {ms(w_ns):g} ms)')
        return
    j = tripped[0]
    problems = []
    held = [i for i in indices(run, j, m) if run.sample(i).status & WATCHDOG_BITS != WATCHDOG_BITS
            or run.sample(i).applied_index != -1]
    if held:
        problems.append(f'the safe state not held while silent: sample {held[0]} (status '
                        f'{run.sample(held[0]).status:#x}, applied {run.sample(held[0]).applied_index})')
    t_k = run.sample(k).target_time_ns
    start = run.sample(j - 1).target_time_ns if j - 1 in run.samples else run.sample(j).target_time_ns - period
    acceptance = next((i for i in indices(run, k + 1, j) if run.sample(i).applied_index == k), k + 1)
    t_a = run.sample(acceptance).target_time_ns if acceptance in run.samples else t_k + period
    lateness = max(0, start - (j - 1) * period)
    reaction = start - t_k
    if reaction < w_ns - period:
        problems.append(f'the safe state from period {j - 1}, {ms(reaction):.2f} ms after sample {k}: before the '
                        f'watchdog of {ms(w_ns):g} ms had passed')
    if start - t_a > w_ns + period + lateness:
        problems.append(f'the safe state from period {j - 1}, {ms(start - t_a):.2f} ms after sample {acceptance} '
                        f'(the command was taken before it): later than W + P = {ms(w_ns + period):g} ms')
    report.judge('W1 watchdog', problems, f'safe from period {j - 1}, {ms(reaction):.2f} ms after sample {k} '
                                          f'(W + P = {ms(w_ns + period):g} ms, tick {ms(lateness):.3f} ms late)')
    base = run.behind(m)
    recovered = [i for i in indices(run, base + 1, base + 3) if not run.sample(i).status & WATCHDOG_BITS
                 and run.sample(i).applied_index >= m]
    report.judge('W3 recovery', [] if recovered else [f'samples {base + 1}..{base + 3} after the command answering '
                                                       f'{m} still show the safe state'],
                 f'command answering {m}, applied from sample {recovered[0]}' if recovered else '')


def voltages(run: Run, report: Report) -> None:
    """R7 with --valve-range: every command's voltages come back as the applied voltages."""
    if 'voltages' not in run.windows:
        return
    first, last = run.windows['voltages']
    sent = {s.answers: s for s in run.sent if s.valid}
    problems, matched = [], 0
    for i in indices(run, first + 1, last + 3):
        s = run.sample(i)
        c = sent.get(s.applied_index)
        if c is None or not first <= s.applied_index <= last or s.status & p.STATUS_VENTING:
            continue
        if (s.applied_valve_a_v, s.applied_valve_b_v) != (c.valve_a_v, c.valve_b_v):
            problems.append(f'sample {i}: applied {s.applied_valve_a_v:g} / {s.applied_valve_b_v:g} V, the command '
                            f'answering {s.applied_index} was {c.valve_a_v:g} / {c.valve_b_v:g} V')
        matched += 1
    if matched < (last - first) // 2:
        problems.append(f'only {matched} of {last - first + 1} commands reported applied')
    report.judge('R7 voltages', problems, f'{matched} commands across {run.options.valve_range} V reported back')


def start_again(run: Run, report: Report) -> None:
    """S7: a START while running is ignored: no REFUSE, no sample 0, the indices go on."""
    if not run.start_again_at:
        return
    problems = []
    if any(g.at > run.start_again_at for g in run.copies.get(0, [])):
        problems.append('sample 0 sent again')
    if any(isinstance(g.datagram, p.Refuse) and g.datagram.session == run.session and g.at > run.start_again_at
           for g in run.events):
        problems.append('a REFUSE of the session')
    if not any(g.at > run.start_again_at for g in run.samples.values()):
        problems.append('no sample after it')
    s, _ = run.windows['start']
    report.judge('S7 start again', problems, f'START at sample {s} ignored' if not problems else '')

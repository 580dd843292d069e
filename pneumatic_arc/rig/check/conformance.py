"""``rig-check``: the checker's sessions in order, then the judgement of each check (:func:`run_checks`)."""

from __future__ import annotations

import time
from collections.abc import Callable

from pneumatic_arc.rig.check import counts, judge, phases, verdicts
from pneumatic_arc.rig.check.checker import Checker
from pneumatic_arc.rig.check.options import CheckOptions
from pneumatic_arc.rig.check.report import Report
from pneumatic_arc.rig.check.running import Run
from pneumatic_arc.rig.link import protocol as p

RESTART_WAIT_S = 60.0
"""After the restart command, how long the checker probes the session for the REFUSE 5 (B2: a START every 0.2 s):
a board restarts in seconds, a simulator that compiles its plant on start in tens of seconds."""


def run_checks(options: CheckOptions, progress: Callable[[str], None] = lambda line: None) -> Report:
    """Every check of :data:`~pneumatic_arc.rig.check.catalogue.CHECKS` against the target at ``options.address``."""
    report = Report(options.target, progress=progress)
    checker = Checker(options, report)
    try:
        checker.version()
        if checker.first_session():
            first_stats = checker.last_stats
            checker.refusals()
            run = phases.main_session(checker)
            if run is not None:
                judged(run, report, first_stats)
            checker.session_zero()
            checker.session_timeout()
            restart(checker)
        heard = checker.probe.received
        report.judge('E datagrams', checker.probe.problems if heard else [
            f'no datagram from {options.target}: is the target listening there?'], f'{heard} datagrams looked at')
    finally:
        checker.close()
    report.finish()
    return report


def judged(run: Run, report: Report, first_stats: p.Stats | None) -> None:
    """Every check of the main session, from what it recorded."""
    if run.failure:
        report.failed('N counts', f'the session broke off: {run.failure}')
    judge.sample_0(run, report)
    judge.applied(run, report)
    judge.status(run, report)
    if run.lockstep:
        verdicts.lockstep(run, report)
    else:
        judge.timing(run, report)
        verdicts.newest(run, report)
        verdicts.watchdog(run, report)
    verdicts.start_again(run, report)
    verdicts.trials(run, report)
    verdicts.safe_flag(run, report)
    verdicts.voltages(run, report)
    reason = run.ended.reason if run.ended is not None else p.ByeReason.STOPPED
    run.checker.closing('X3 closing', run.closing, run.session, reason)
    counts.end(run, report)
    counts.counts(run, report, first_stats)


def restart(checker: Checker) -> None:
    """S4 restart: a session running when the target restarts; its START probe then gets REFUSE 5."""
    if checker.options.restart is None:
        return
    session = checker.new_session()
    got = checker.ask(checker.hello(session))
    if got is None or not isinstance(got.datagram, p.Welcome):
        checker.report.failed('S4 restart', 'the session to restart did not open')
        return
    run = Run(checker, session, got.datagram)
    run.probe.send(p.Start(session))
    run.drive(run.answer, samples=100)
    checker.options.restart()
    checker.probe.restarted()  # E7: a target counts its datagrams from 0 again after it starts
    restarted = time.monotonic()
    while time.monotonic() - restarted < RESTART_WAIT_S:
        checker.probe.send(p.Start(session))
        refuse, _ = checker.probe.first(p.Refuse, session, 0.2)
        if refuse is not None:
            d = refuse.datagram
            assert isinstance(d, p.Refuse)
            checker.report.judge('S4 restart', [] if d.reason == p.Refusal.NO_SESSION else [
                f'REFUSE {int(d.reason)}, not 5: "{d.text}"'],
                f'REFUSE 5 {time.monotonic() - restarted:.1f} s after the restart')
            return
    checker.report.failed('S4 restart', f'no REFUSE of the session within {RESTART_WAIT_S:g} s of the restart')

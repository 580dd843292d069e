"""Commands on the node graph and its bags: experiment, evaluate, replay, bag repair."""

from __future__ import annotations

import argparse
import difflib
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from plant_sim.param_spec import check_value, with_overrides
from pneumatic_arc import strict_json
from pneumatic_arc.assignments import read_assignment
from pneumatic_arc.bag import reader as bag_reader
from pneumatic_arc.bag.provenance import Provenance, mixed_modes, provenance
from pneumatic_arc.cli import outputs
from pneumatic_arc.cli.common import UserError, _bag_summary, _parse_sets, _print_summary, check_config_options
from pneumatic_arc.evaluation.motion_report import closed_loop, motion_tables, run_label
from pneumatic_arc.evaluation.report import comparison_table, noise_floor_kpa
from pneumatic_arc.experiment import config as config_file
from pneumatic_arc.experiment import footprint, scenario
from pneumatic_arc.experiment.live_changes import live_changes
from pneumatic_arc.experiment.motion import check_controller
from pneumatic_arc.rig.bridge.params import FIELDS, BridgeParams
from pneumatic_arc.tables import write_columns_csv

SESSION_SETS = ('backend', 'rig_address', 'mode', 'expected_subscribers', 'wait_for_recorder', 'autostart')
BRIDGE_PARAMETERS = tuple(name for name in FIELDS if name not in SESSION_SETS)
"""plant_node parameters a session may set (--bridge-param); the rest the session sets itself."""


def _bridge_value(pair: str) -> tuple[str, bool | int | float]:
    """``--bridge-param NAME=VALUE``: the value read as YAML 1.2 (:mod:`pneumatic_arc.assignments`) and
    checked by the bridge's own rule for NAME."""
    name, value = read_assignment(pair, '--bridge-param')
    if name in SESSION_SETS:
        msg = (f'--bridge-param: {name} is the session\'s to set (from --mode, --rig and the graph it starts), '
               'not a --bridge-param.')
        raise UserError(msg)
    if name not in BRIDGE_PARAMETERS:
        near = difflib.get_close_matches(name, BRIDGE_PARAMETERS, n=3, cutoff=0.6)
        hint = f'nearest: {", ".join(near)}' if near else f'one of {", ".join(BRIDGE_PARAMETERS)}'
        msg = f'--bridge-param: {name!r} is not a parameter of the bridge a session may set ({hint}).'
        raise UserError(msg)
    return name, check_value(BridgeParams, name, value, '--bridge-param')


def bridge_params(pairs: list[str]) -> dict[str, str]:
    """The ``--bridge-param`` items, checked together by the bridge's rules (a safe voltage off the
    closed centre, a margin above the limit), as ``-p`` values of the types the node declares (5 for
    a float is 5.0)."""
    values = dict(_bridge_value(pair) for pair in pairs)
    with_overrides(BridgeParams(), values, '--bridge-param')
    return {name: ('true' if v else 'false') if isinstance(v, bool) else repr(v) if isinstance(v, float) else str(v)
            for name, v in values.items()}


def _rig(backend: str | None, address: str | None) -> dict[str, str]:
    """The bridge's ``backend`` and ``rig_address`` from ``--backend`` and ``--rig``, checked by the backend's
    own rule before any node starts: ``--rig`` alone is an I/O target (``udp``); another backend takes
    ``--rig`` as its ``rig_address``, in whatever form it reads."""
    if backend is None and address is None:
        return {}
    from pneumatic_arc.rig.bridge import registry
    name = backend or 'udp'
    if name not in registry.names():
        raise UserError(f'--backend: {name!r} is not an installed rig backend: give {registry.choices()} '
                        '(`pneumatic-arc rig-check --backends` lists them).')
    if name == 'udp':
        from pneumatic_arc.rig.link.address import parse_address, resolve_address
        try:
            resolve_address(address or '')  # the bridge's own rule, before any node starts
            host, port = parse_address(address or '')
        except ValueError as exc:
            raise UserError(f'--rig: {exc}.') from None
        address = f'udp://{host}:{port}'
    try:
        registry.load(name).check(BridgeParams(backend=name, rig_address=address or ''))
    except ValueError as exc:
        raise UserError(str(exc).replace('plant_node: rig_address', '--rig')) from None
    return {'backend': name, 'rig_address': address or ''}


def cmd_experiment(args: argparse.Namespace) -> int:
    from pneumatic_arc.experiment import session
    from pneumatic_arc.realtime import RealtimeRequest

    try:
        RealtimeRequest(priority=args.realtime_priority)  # the nodes' own rule, checked before any starts
    except ValueError as exc:
        raise UserError(str(exc).replace('realtime_priority =', '--realtime-priority')) from None

    rig = _rig(args.backend, args.rig)
    rig.update(bridge_params(args.bridge_param))
    if args.no_intra_process and not args.compose:
        raise UserError('--no-intra-process is for --compose: a process a node has nothing to hand over in a process.')
    if args.bag:
        outputs.new_bag_directory(args.bag, '--bag')
    sc = scenario.load(args.scenario)
    check_controller(sc, args.motion)
    if sc.reference_spec['type'] == 'stiffness':
        msg = (f'{args.scenario}: a stiffness reference is worked out from the estimates each period, which the '
               'in-process runner does: run it with `pneumatic-arc simulate`; a session tracks a pressure reference.')
        raise UserError(msg)
    stamp = time.strftime('%Y%m%d-%H%M%S')
    bag = Path(args.bag) if args.bag else Path('bags') / f'{sc.name}_{args.controller}_{stamp}'
    footprint.check(sc, *footprint.session_needs(bag))  # before any node starts
    check_config_options(args)
    params = Path(args.config) if args.config else None
    config_file.check_session_file(params if params is not None else config_file.session_file(args.controller))
    motion_params = Path(args.motion_config) if args.motion_config else None
    if motion_params is not None or config_file.session_file(args.motion).exists():
        config_file.check_session_file(motion_params or config_file.session_file(args.motion))
    print(f'session {sc.name} / {args.controller.upper()}: {args.mode}, '
          f'{"one process" if args.compose else "a process per node"}, '
          f'rig {rig.get("rig_address", "simulated in the bridge")}, bag {bag}', file=sys.stderr, flush=True)
    try:
        result = session.run_session(sc, args.controller, bag, params_file=params, mode=args.mode, motion=args.motion,
                                     motion_params_file=motion_params,
                                     compose=args.compose, intra_process=not args.no_intra_process,
                                     quiet=args.quiet, plant_overrides=rig,
                                     respawn=(f'{args.controller}_node',) if args.respawn_controller else (),
                                     realtime=session.realtime_setup(args.realtime_priority, args.lock_memory),
                                     announce=True)
    except session.SessionError as exc:
        raise UserError(str(exc)) from None
    if result.stopped_by is not None:
        print(_stopped_line(result), file=sys.stderr, flush=True)
        if not (result.bag / 'metadata.yaml').exists():
            return result.exit_status  # stopped before the recorder had a bag to close: nothing to evaluate
    _, _, summary, partial = _bag_summary(result.bag)
    summary['wall_time_s'] = result.wall_time_s
    summary['timing'] = result.stats
    if args.json:
        print(strict_json.dumps(summary, indent=2))
    else:
        _print_summary(summary, session=True)
        t = result.stats
        if t.get('latency_p50_ms') is not None:
            print(timing_line(t))
        cpu = {n: v for n, v in t.get('cpu_ms_per_period', {}).items() if v is not None}
        if cpu:
            print('CPU per period in steady state [ms]: ' + ', '.join(f'{n} {v:.3f}' for n, v in cpu.items()))
        if any(t.get(k) for k in ('safe_state_periods', 'overpressure_periods', 'overpressure_periods_a',
                                  'end_position_periods')):
            print(f"safety: {t.get('safe_state_periods', 0)} periods with both valves in the safe state (stale "
                  f"commands), {t.get('overpressure_periods_a', 0)} / {t.get('overpressure_periods', 0)} periods "
                  f"held or vented by chamber A's / chamber B's over-pressure limit, "
                  f"{t.get('end_position_periods', 0)} periods past a software end position")
        if t.get('restarts'):
            print('restarted: ' + ', '.join(f'{n} x{c}' for n, c in t['restarts'].items()))
        print(f'bag: {result.bag}' + (' (partial: the session was interrupted)' if partial or result.interrupted
                                      else ''))
        _warn_if_behind(t, sc.steps)
    return result.exit_status


def timing_line(t: dict[str, Any]) -> str:
    """The session's ``timing:`` line from the bridge's statistics: the loop's speed, from its first
    period to its last (start-up and shut-down left out), its latency, and its lost periods."""
    return (f"timing: the loop ran at {t.get('real_time_factor', 0):.2f}x real time (its periods alone, start-up "
            f"left out), sensor-to-command latency p50 {t['latency_p50_ms']:.2f} ms, p99 {t['latency_p99_ms']:.2f} ms, "
            f"{without_fresh_command(t.get('missing_commands', 0))}, {overrun_periods(t.get('overruns', 0))}")


MISSED_WARNING_FRACTION = 0.01
"""A real-time session whose rig went without a fresh command, or skipped its sample (an overrun), in
more periods than this is said not to have held real time (the set-up's aim,
docs/explanation/realtime.md)."""


def _warn_if_behind(timing: dict[str, Any], steps: int) -> None:
    """One line on stderr when a real-time session missed its rate: its data are valid, its timing not."""
    missed = int(timing.get('missing_commands') or 0)
    overruns = int(timing.get('overruns') or 0)
    if timing.get('latency_p50_ms') is None or steps <= 0 or max(missed, overruns) <= MISSED_WARNING_FRACTION * steps:
        return
    print(f'warning: the session did not hold real time: of {steps} periods, {without_fresh_command(missed)} '
          f'({missed / steps:.1%}) and {overrun_periods(overruns)} ({overruns / steps:.1%}); its results are not '
          'those of its rate (a loaded machine? docs/explanation/realtime.md says what holds 1 kHz)', file=sys.stderr)


def _stopped_line(result: Any) -> str:
    """What the session says when a signal stopped it: the signal, the nodes, the bag."""
    from pneumatic_arc.experiment.supervisor import signal_name

    killed = f"; {', '.join(result.killed)} did not stop in time and were killed" if result.killed else ''
    if (result.bag / 'metadata.yaml').exists():
        bag = f'the bag is kept at {result.bag} (partial)'
    elif result.bag.exists():
        bag = f'the bag at {result.bag} was not closed: `pneumatic-arc bag repair {result.bag}` rebuilds it'
    else:
        bag = f'no bag was recorded at {result.bag}'
    return f'pneumatic-arc: stopped by {signal_name(result.stopped_by)}: every node stopped{killed}; {bag}.'


def without_fresh_command(count: int) -> str:
    """The bridge's ``missing_commands``, as experiment and evaluate both say it."""
    return f'{count} periods without a fresh command'


def overrun_periods(count: int) -> str:
    """The bridge's ``overruns`` (sample indices the rig skipped), as experiment and evaluate both say it."""
    return f'{count} overrun periods without a sample'


def gaps_note(rec: bag_reader.Recording, mode: str | None, timing: dict[str, Any] | None = None) -> str:
    """What evaluate says of the periods a bag lacks ('' for none); ``mode`` and the bridge's ``timing``
    as its provenance has them.

    Unreadable messages are damage. A period without a valve B command is damage in a lockstep
    bag, where every sample is answered. In a real-time bag it is one of two things, said apart: a
    period the rig never sampled (the bridge's overruns, by the same name as ``experiment`` gives
    them), or a sample the chain never answered (a late chain answers the newest sample, not the
    backlog) or whose command the recorder missed. The bridge's periods without a fresh command are
    not gaps in the bag (a late command is recorded at its period); they are said beside them.
    """
    realtime = mode == 'realtime'
    lost = [f'{rec.unreadable_messages} unreadable message(s)'] if rec.unreadable_messages else []
    if rec.missing_periods and not realtime:
        lost.append(f'{rec.missing_periods} control periods without data')
    note = f' (the bag is damaged: {", ".join(lost)}; the metrics cover the rest)' if lost else ''
    if not realtime:
        return note
    unanswered = rec.missing_periods - rec.unsampled_periods
    parts = [overrun_periods(rec.unsampled_periods)] if rec.unsampled_periods else []
    if unanswered:
        parts.append(f'{unanswered} samples without a valve B command (the chain never answered them, or the '
                     'recorder missed the command)')
    if parts:
        note += f' ({"; ".join(parts)}; the metrics cover the rest)'
    fresh = int((timing or {}).get('missing_commands') or 0)
    if fresh:
        note += f' (the bridge counted {without_fresh_command(fresh)}: the rig held the command before)'
    return note


def _rig_of(custom: dict[str, str]) -> str:
    """'<identity> over udp at HOST:PORT' for a bag of a rig session ('' for the in-process simulator)."""
    try:
        info = json.loads(custom.get('rig', '{}'))
    except ValueError:
        return ''
    if info.get('backend') != 'udp':
        return ''
    target = info.get('target') or {}
    return f"{target.get('identity', '?')} over udp at {info.get('address', '?')}"


def _check_window(path: Path, time_s: np.ndarray, sc: scenario.Scenario) -> None:
    """One sentence for a bag with no period in its scenario's metrics window (it ended before)."""
    if np.any(time_s >= sc.metrics_start_s):
        return
    end = f'ends at bag time {time_s[-1]:.3f} s' if len(time_s) else 'holds no period'
    msg = (f'{path}: the bag {end}, before the metrics window starts (metrics.start_s = {sc.metrics_start_s:g} s): '
           'there is nothing to evaluate.')
    raise UserError(msg)


def _banner(head: str, rec: bag_reader.Recording, made: Provenance) -> str:
    """evaluate's line for one bag: what it is, how it was made, what it lacks."""
    note = head + (' (partial bag: the session ended early)' if rec.partial else '')
    if made.describe():
        note += f' ({made.describe()})'
    rig = _rig_of(rec.custom_data)
    if rig:
        note += f' (rig: {rig})'
    if rec.custom_data.get('recovered') == 'true':
        note += f" (recovered by `bag repair` after a crash: {rec.custom_data.get('recovered_messages')} messages)"
    return note + gaps_note(rec, made.mode, made.timing)


def run_labels(kinds: list[str], summaries: list[dict[str, Any]], made: list[Provenance],
               bags: list[str]) -> list[str]:
    """Each bag's name in evaluate's tables and figures: valve B's controller, valve A's where it ran in
    closed loop, the timing mode where the bags differ in it, and the bag where two names are still alike."""
    labels = [run_label(kind, s) for kind, s in zip(kinds, summaries, strict=True)]
    if mixed_modes(made):
        labels = [f'{label} ({m.mode})' if m.mode else label for label, m in zip(labels, made, strict=True)]
    return [f'{label} [{Path(bag).name}]' if labels.count(label) > 1 else label
            for label, bag in zip(labels, bags, strict=True)]


def cmd_evaluate(args: argparse.Namespace) -> int:
    from pneumatic_arc.evaluation import figures

    if args.plots:
        outputs.output_directory(args.plots, '--plots')
    if args.report:
        outputs.output_file(args.report, '--report', example='report.md')
        if not args.plots:
            outputs.output_directory(str(Path(args.report).parent / 'figures'), '--report')
    drawing = bool(args.plots or args.report)
    read = [_read_for_evaluate(Path(name), drawing=drawing) for name in args.bag]
    rows = [(sc, controller, summary) for sc, controller, summary, *_ in read]
    made_all = [made for *_, made, _, _ in read]
    labels = run_labels([r[1] for r in rows], [r[2] for r in rows], made_all, args.bag)
    notes: list[str] = []
    for name, (sc, controller, summary, rec, made, changes, _floor) in zip(args.bag, read, strict=True):
        note = _banner(f'{name}: {sc.name} / {run_label(controller, summary)}', rec, made)
        changed = [f'{name}: parameter changed at {c.describe()}' for c in changes]
        notes += [note, *changed]
        if args.json:
            print(strict_json.dumps(summary))  # JSON Lines: one object per bag, one line each
        else:
            print('\n'.join([note, *changed]))
    table = '\n\n'.join(t for t in (comparison_table(rows, labels), motion_tables(rows, labels)) if t)
    if not args.json:
        print(table)
    if mixed_modes(made_all):
        print('warning: this comparison mixes real-time and lockstep bags: in real time a period can go '
              'without a fresh command, so their errors are not measured alike', file=sys.stderr)
    drawn: list[Path] = []
    if drawing:
        out = Path(args.plots) if args.plots else Path(args.report).parent / 'figures'
        drawn = figures.draw(_series(labels, read), out)
        print(f'{len(drawn)} figures written to {out}/', file=sys.stderr)
    if args.report:
        figures.markdown_report(table, drawn, Path(args.report), notes)
        print(f'report written to {args.report}', file=sys.stderr)
    return 0


def _series(labels: list[str], read: list[tuple[Any, ...]]) -> list[Any]:
    """What evaluate draws of each bag (:class:`pneumatic_arc.evaluation.figures.Series`)."""
    from pneumatic_arc.evaluation import figures

    return [figures.Series(label, sc.name, controller, rec.data, tuple((c.time_s, c.setting()) for c in changes),
                           metrics_start_s=sc.metrics_start_s, noise_floor_kpa=floor,
                           motion_controller=summary['motion_controller'] if closed_loop(summary) else 'open_loop')
            for label, (sc, controller, summary, rec, _, changes, floor) in zip(labels, read, strict=True)]


def _read_for_evaluate(path: Path, *, drawing: bool) -> tuple[Any, ...]:
    """(scenario, valve B's controller, summary, recording, provenance, live changes, the sensor's noise
    floor or None) of one bag, its metrics window checked."""
    rec = bag_reader.read(path)
    sc, controller, summary, _ = _bag_summary(path, rec)
    _check_window(path, rec.data['time_s'], sc)
    # the simulated sensor's floor; a rig's recording (no true pressure) has a sensor of its own
    has_truth = bool(np.any(np.isfinite(rec.data['p_b_true_pa'])))
    floor = noise_floor_kpa(sc) if drawing and has_truth else None
    changes = live_changes(rec.custom_data, rec.parameter_updates)
    return sc, controller, summary, rec, provenance(rec.custom_data), changes, floor


def cmd_replay(args: argparse.Namespace) -> int:
    from pneumatic_arc.experiment import replay

    if args.out:
        outputs.output_directory(args.out, '--out')
    rec = bag_reader.read(Path(args.bag))
    try:
        result = replay.replay(rec, _parse_sets(args.set),
                               motion_overrides=_parse_sets(args.set_motion, '--set-motion'))
    except replay.ReplayError as exc:
        raise UserError(str(exc)) from None
    given = [*args.set, *(f'{pair} (valve A)' for pair in args.set_motion)]
    changed = ', '.join(given) if given else 'none (the bag\'s own parameters)'
    print(f'replayed {args.bag} ({result.controller.upper()}, {len(rec.data["time_s"])} periods), overrides: {changed}')
    for change in result.applied:
        print(f'applied the live change at {change.describe()}')
    for change, why in result.not_applied:
        print(f'not applied: the live change at {change.describe()} ({why})')
    print(f"{'column':<26}{'max |replayed - recorded|':>28}")
    for name, value in result.max_abs_difference.items():
        print(f'{name:<26}{value:>28.6g}')
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        write_columns_csv(out / 'replay.csv', {'time_s': rec.data['time_s'], **result.data})
        print(f'replayed series written to {out}/replay.csv')
    return 0


def cmd_bag_repair(args: argparse.Namespace) -> int:
    from pneumatic_arc.bag.repair import repair

    result = repair(Path(args.bag))
    if not result.repaired:
        print(f'{result.bag}: {result.reason}')
        return 0
    if not result.rebuilt:
        print(f'{result.bag}: {result.reason} ({result.messages} messages up to bag time '
              f'{result.last_stamp_ns / 1e9:.3f} s)')
        return 0
    kept = ', '.join(p.name for p in result.kept)
    print(f'{result.bag}: rebuilt from {result.messages} messages up to bag time {result.last_stamp_ns / 1e9:.3f} s '
          f'({result.reason}); the originals are kept beside it: {kept}')
    return 0

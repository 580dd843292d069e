"""Commands on the in-process loop: simulate, tune, sweep, demo."""

from __future__ import annotations

import argparse
import dataclasses
import shlex
import sys
import time
from pathlib import Path
from typing import Any, TextIO

from plant_sim.param_spec import ParameterError
from pneumatic_arc import __version__, strict_json
from pneumatic_arc.assignments import read_value
from pneumatic_arc.cli import outputs
from pneumatic_arc.cli.common import (
    REFERENCE_SCENARIOS,
    UserError,
    _bag_summary,
    _load_area_map,
    _print_summary,
    _progress,
    _save_series,
    _summary,
    output_file,
    run_overrides,
    session_config,
)
from pneumatic_arc.control import registry
from pneumatic_arc.evaluation.report import comparison_table
from pneumatic_arc.experiment import config as config_file
from pneumatic_arc.experiment import engine, footprint, runner, scenario, tuning
from pneumatic_arc.experiment.motion import check_controller
from pneumatic_arc.progress import Progress


def cmd_simulate(args: argparse.Namespace) -> int:
    entered = time.perf_counter()
    sc = scenario.load(args.scenario)
    footprint.check(sc, footprint.runner_need('simulate', out=Path(args.out) if args.out else None))
    cfg = session_config(args)
    valve_b, valve_a = run_overrides(args)
    result = runner.run(sc, args.controller, seed=args.seed, config=cfg, area_map=_load_area_map(args.area_map),
                        overrides=valve_b, motion_overrides=valve_a, progress=None if args.json else _progress(sc.name),
                        motion=args.motion)
    summary = _summary(result)
    summary['outside_loop_s'] = time.perf_counter() - entered - result.wall_time_s
    if args.out:
        _save_series(result, Path(args.out), summary)
    if args.json:
        print(strict_json.dumps(summary, indent=2))
    else:
        _print_summary(summary)
        if summary['outside_loop_s'] > COMPILE_NOTE_S:
            print(f"and {summary['outside_loop_s']:.1f} s outside the loop ({result.startup_s:.1f} s of it in the "
                  "run's start-up): numba compiled what this pair of controllers runs into its cache, once for "
                  'these sources (`make setup` compiles every pair ahead)')
        if args.out:
            print(f'time series written to {args.out}/')
    return 0


COMPILE_NOTE_S = 5.0
"""Time outside the loop longer than this [s] is said: with a warm cache reading the files, loading the
compiled loop and the metrics take about a second, so a longer one compiled."""


def cmd_tune(args: argparse.Namespace) -> int:
    if args.budget < 1:
        msg = f'--budget must be at least 1, not {args.budget}.'
        raise UserError(msg)
    _check_where(args)
    try:
        variants = [tuning.parse_variant(text) for text in args.plant_variant or []]
        scenarios = tuning.with_variants([scenario.load(p) for p in args.scenario], variants)
        tuning.check_scorable(scenarios)
        _check_motion_types(scenarios, (tuning.session_of(args.controller)[1],))
        weights = tuning.weights_of(scenarios, _weighed(args.weight or [], args.scenario))
    except ParameterError as exc:
        raise UserError(str(exc)) from None
    footprint.check_runs(scenarios, 'tune', copies=_runs_at_once(args))
    if args.batch < 1:
        raise UserError(f'--batch must be at least 1, not {args.batch}.')
    if args.storage and args.sampler in ('legacy', 'compass'):
        raise UserError('--storage keeps an Optuna study: it needs --sampler cmaes or tpe.')
    if args.storage:
        from pneumatic_arc.experiment import optuna_search
        try:
            optuna_search.open_journal(Path(args.storage))  # before any work: the file, not an hour in
        except optuna_search.StorageError as exc:
            raise UserError(str(exc)) from None
    if args.from_config and args.sampler == 'legacy':
        raise UserError('--from-config starts an Optuna study: it needs --sampler cmaes or tpe.')
    if args.sampler == 'compass' and not args.from_config:
        raise UserError('--sampler compass searches about the gains in --config: add --from-config.')
    shipped = config_file.session_file(args.controller)
    if args.dry_run:
        cfg_path = Path(args.config) if args.config else shipped
    else:
        cfg_path = output_file(args.config, shipped, '--config', hint=', or --dry-run')
    cfg = tuning.base_config(args.controller, cfg_path)
    bar = Progress(args.budget, f'tune {args.controller} ({args.sampler})')

    def report(n: int, trial: tuning.Trial, best: tuning.Trial) -> None:
        bar.step(n, f'[{n:>3}/{args.budget}] cost {trial.cost:8.4f}  best so far {best.cost:8.4f} at '
                 + ' '.join(f'{k}={v:.4g}' for k, v in best.values.items()), {'best': f'{best.cost:.4f}'})

    try:
        if args.sampler == 'legacy':
            trials = tuning.tune(args.controller, scenarios, cfg, budget=args.budget, seed=args.seed,
                                 jobs=args.jobs, cluster=args.cluster, weights=weights, progress=report)
        elif args.sampler == 'compass':
            from pneumatic_arc.experiment import compass_search
            trials = compass_search.tune(args.controller, scenarios, cfg, budget=args.budget, jobs=args.jobs,
                                         cluster=args.cluster, weights=weights, progress=report)
        else:
            from pneumatic_arc.experiment import optuna_search
            storage = Path(args.storage) if args.storage else None
            trials = optuna_search.tune(
                args.controller, scenarios, cfg, budget=args.budget, sampler=args.sampler, seed=args.seed,
                jobs=args.jobs, cluster=args.cluster, batch=args.batch, storage=storage, progress=report,
                weights=weights,
                start=tuning.config_in_box(args.controller, cfg) if args.from_config else None,
                resumed=lambda n: print(f'resuming the study in {storage}: {n} trials found', flush=True))
    except KeyboardInterrupt:
        bar.close()
        again = ' the same command resumes it' if args.storage else ' nothing was kept (--storage FILE keeps a study)'
        print(f'tune: interrupted;{again}', file=sys.stderr)
        return 130
    bar.close()
    best = min(trials, key=lambda t: t.cost)
    print(f'best cost {best.cost:.4f}: ' + ', '.join(f'{k} = {v:.6g}' for k, v in best.values.items()))
    if args.dry_run:
        return 0
    new = tuning.apply(cfg, args.controller, best.values)
    command = 'pneumatic-arc tune ' + ' '.join(shlex.quote(a) for a in sys.argv[2:])
    header_lines = [f'{args.controller.upper()} session parameters of pneumatic_arc {__version__} '
                    '(ROS 2 parameter file).',
                    'Values not searched by the commands below are kept from the file it read.']
    config_file.write(cfg_path, new, args.controller,
                      '\n'.join(header_lines + _stages(args, command, best.cost, cfg_path)))
    print(f'wrote {cfg_path}')
    return 0


def _stages(args: argparse.Namespace, command: str, cost: float, read: Path) -> list[str]:
    """The header's tuning commands: this one, after the stages of the file it read when the search
    started from that file's gains (``--from-config``), so the header holds the whole procedure."""
    line = f'tuned {args.controller}: {command}  (cost {cost:.4f})'
    if not args.from_config or not read.is_file():
        return [line]
    earlier = [text[2:] for text in read.read_text().splitlines() if text.startswith(f'# tuned {args.controller}')]
    if not earlier:
        return [line]
    return [*earlier, line.replace(f'tuned {args.controller}: ', f'tuned {args.controller}, then: ', 1)]


def _weighed(items: list[str], files: list[str]) -> dict[int, float]:
    """``tune --weight FILE=W`` items as {index of FILE among the scenario files: W}; ParameterError."""
    where = {Path(f).resolve(): i for i, f in enumerate(files)}
    weighed: dict[int, float] = {}
    for item in items:
        name, sep, value = item.rpartition('=')
        index = where.get(Path(name).resolve()) if sep else None
        if index is None:
            msg = f'--weight {item!r}: write FILE=W with FILE one of the scenario files tuned on.'
            raise ParameterError(msg)
        weight = read_value(value, what=f'--weight {item!r}')
        if isinstance(weight, bool) or not isinstance(weight, (int, float)):
            msg = f'--weight {item!r}: {value!r} is not a number.'
            raise ParameterError(msg)
        weighed[index] = float(weight)
    return weighed


def cmd_sweep(args: argparse.Namespace) -> int:
    from pneumatic_arc.experiment import sweep

    if args.variants < 1:
        msg = f'--variants must be at least 1, not {args.variants}.'
        raise UserError(msg)
    _check_where(args)
    if args.plot:
        outputs.figure_file(args.plot, '--plot')
    scenarios = [scenario.load(path) for path in args.scenario]
    controllers = tuple(dict.fromkeys(args.controller or registry.names('b')))
    motions = tuple(dict.fromkeys(args.motion or (runner.DEFAULT_MOTION,)))
    _check_motion_types(scenarios, motions)
    footprint.check_runs(scenarios, 'sweep', copies=_runs_at_once(args))
    names = [sc.name for sc in scenarios]
    if len(set(names)) < len(names):
        raise UserError('sweep: two of the scenarios have the same name; give each reference its own.')
    table = sys.stderr if args.json else sys.stdout  # with --json, stdout is the JSON alone
    pairs = [(c, m) for m in motions for c in controllers]
    print(f"{', '.join(names)}: {', '.join(sweep.label(c, m).upper() for c, m in pairs)} on {args.variants} plants "
          'drawn from ' + ', '.join(f'{k} {lo:g}..{hi:g}' for k, (lo, hi) in sweep.RANGES.items()), flush=True,
          file=table)
    runs = len(pairs) * args.variants * len(scenarios)
    bar = Progress(runs, 'sweep', stream=sys.stderr, every=max(1, runs // 10))
    outcomes = sweep.sweep(scenarios, args.variants, seed=args.seed, jobs=args.jobs, cluster=args.cluster,
                           progress=lambda n: bar.step(n, f'{n}/{runs} runs', {}), controllers=controllers,
                           motions=motions)
    bar.close()
    position = any(registry.spec(m, 'a').closed_loop_motion for m in motions)
    statistics: dict[str, dict[str, dict[str, float | int]]] = {}
    compared: dict[str, list[dict[str, object]]] = {}
    for sc in scenarios:
        if len(scenarios) > 1:
            print(f'\n{sc.name}', file=table)
        statistics[sc.name] = {sweep.label(c, m): sweep.statistics(outcomes, c, sc.name, m) for c, m in pairs}
        _print_sweep_table(statistics[sc.name], position, table)
        compared[sc.name] = []
        for quantity, ahead, behind, _ in sweep.comparisons(controllers, motions):
            r = sweep.ratio_summary(sweep.pair_ratios(outcomes, sc.name, quantity, ahead, behind))
            compared[sc.name].append({'quantity': quantity, 'arc': ahead, 'comparator': behind, **r})
            print(f"{ahead.upper()} ahead of {behind.upper()} on the true peak {quantity} error in "
                  f"{round(r['arc_ahead_fraction'] * args.variants)} of {args.variants} plants; peak ratio median "
                  f"{r['arc_over_pid_peak_median']:.2f}, p90 {r['arc_over_pid_peak_p90']:.2f}", file=table)
    for o in outcomes:
        if not o.stable:
            x = f', true max |e_x| {o.true_max_x_m * 1e3:.1f} mm' if o.true_max_x_m is not None else ''
            print(f'unstable: {o.scenario}, variant {o.variant}, {o.label.upper()}, true max '
                  f'{o.true_max_pa / 1e3:.1f} kPa{x}, ' + ', '.join(f'{k}={v:.4g}' for k, v in o.plant.items()),
                  file=table)
    if args.plot:
        _sweep_plot(outcomes, Path(args.plot), names, controllers, motions, args.variants)
        print(f'figure written to {args.plot}', file=table)
    if args.json:
        print(strict_json.dumps(_sweep_json(args, names, (controllers, motions), statistics, compared, outcomes),
                                indent=2))
    return 0


def _check_motion_types(scenarios: list[scenario.Scenario], motions: tuple[str, ...]) -> None:
    """Every valve A controller follows every scenario's motion type
    (:func:`~pneumatic_arc.experiment.motion.check_controller`), checked before any run starts."""
    for sc in scenarios:
        for motion in motions:
            check_controller(sc, motion)


def _print_sweep_table(stats: dict[str, dict[str, float | int]], position: bool, table: TextIO) -> None:
    """One row a pair of controllers: stable and unstable runs, the true pressure's (and position's) errors."""
    head = (f"{'controllers':<22}{'stable':>8}{'unstable':>10}{'max: median':>13}{'p90':>8}{'worst':>8}"
            f"{'mean: median':>14}{'p90':>8}{'worst':>8}   [kPa, true pressure]")
    if position:
        head += f"{'x max: median':>17}{'p90':>8}{'worst':>8}{'x mean: median':>16}{'p90':>8}{'worst':>8}   [mm]"
    print(head, file=table)
    for name, st in stats.items():
        cells = [f"{st.get(f'true_{m}_pa_{q}', float('nan')) / 1e3:8.2f}" for m in ('max', 'mean')
                 for q in ('median', 'p90', 'worst')]
        row = (f"{name.upper():<22}{st['runs'] - st['unstable']:>8}{st['unstable']:>10}{cells[0]:>13}{cells[1]}"
               f"{cells[2]}{cells[3]:>14}{cells[4]}{cells[5]}")
        if position:
            x = [f"{st.get(f'true_{m}_x_m_{q}', float('nan')) * 1e3:8.3f}" for m in ('max', 'mean')
                 for q in ('median', 'p90', 'worst')]
            row += f'   {x[0]:>17}{x[1]}{x[2]}{x[3]:>16}{x[4]}{x[5]}'
        print(row, file=table)


def _sweep_plot(outcomes: list[Any], path: Path, names: list[str], controllers: tuple[str, ...],
                motions: tuple[str, ...], variants: int) -> None:
    """One reference: histograms of every pair's errors; a family: the first comparison's ratios per reference."""
    from pneumatic_arc.evaluation.figures import sweep_histogram, sweep_ratio_figure
    from pneumatic_arc.experiment import sweep

    if len(names) == 1:
        sweep_histogram(outcomes, path, names[0])
        return
    found = sweep.comparisons(controllers, motions)
    if not found:
        raise UserError('sweep --plot of a family compares ARC with its comparator: run both of one valve.')
    quantity, ahead, behind, _ = found[0]
    sweep_ratio_figure({n: sweep.pair_ratios(outcomes, n, quantity, ahead, behind) for n in names}, path, variants,
                       f'{ahead.upper()} / {behind.upper()} true peak {quantity} error')


def _sweep_json(args: argparse.Namespace, names: list[str], pairs: tuple[tuple[str, ...], tuple[str, ...]],
                statistics: dict[str, Any],
                compared: dict[str, list[dict[str, object]]], outcomes: list[Any]) -> dict[str, object]:
    """``sweep --json``: the statistics a pair, the comparisons (``ratio``: the one comparison, where
    there is exactly one), every run."""
    def one(items: list[dict[str, object]]) -> dict[str, object] | None:
        return {k: v for k, v in items[0].items() if k not in ('quantity', 'arc', 'comparator')} \
            if len(items) == 1 else None
    where = {'controllers': list(pairs[0]), 'motions': list(pairs[1])}
    if len(names) == 1:
        head: dict[str, object] = {'scenario': names[0], 'variants': args.variants, 'seed': args.seed, **where,
                                   'statistics': statistics[names[0]], 'ratio': one(compared[names[0]]),
                                   'comparisons': compared[names[0]]}
    else:
        head = {'scenarios': names, 'variants': args.variants, 'seed': args.seed, **where, 'statistics': statistics,
                'ratio': {n: one(compared[n]) for n in names}, 'comparisons': compared}
    return {**head, 'runs': [dataclasses.asdict(o) for o in outcomes]}


def _check_where(args: argparse.Namespace) -> None:
    """``--jobs`` and ``--cluster`` make sense before any work starts; beyond the CPUs, one line says
    how many worker processes run."""
    if args.jobs < 1:
        raise UserError(f'--jobs must be at least 1, not {args.jobs}.')
    if args.cluster is not None:
        engine.parse_cluster(args.cluster)
    note = engine.cpu_cap_note(args.jobs, args.cluster)
    if note is not None:
        print(f'pneumatic-arc: {note}', file=sys.stderr, flush=True)


def _runs_at_once(args: argparse.Namespace) -> int:
    """Runs held in this machine's memory at once: one a local worker process (none on a remote cluster,
    whose workers check their own memory before each run)."""
    if args.cluster is None:
        return engine.worker_processes(args.jobs)
    how, where = engine.parse_cluster(args.cluster)
    return engine.worker_processes(int(where)) if how == 'local' else 0


def cmd_demo(args: argparse.Namespace) -> int:
    """Both reference scenarios with ARC and PID: sessions through the node graph (default) or in process."""
    from pneumatic_arc.experiment import session

    root = config_file.SCENARIO_DIR
    out = Path(args.bags) / time.strftime('demo_%Y%m%d-%H%M%S')
    rows = []
    for name in REFERENCE_SCENARIOS:
        sc = scenario.load(root / f'{name}.yaml')
        for kind in registry.names('b'):
            if args.in_process:
                result = runner.run(sc, kind, progress=_progress(f'{name} {kind}'))
                summary = _summary(result)
                where = 'in process'
            else:
                print(f'session {name} / {kind.upper()} ...', flush=True)
                try:
                    ran = session.run_session(sc, kind, out / f'{name}_{kind}', compose=args.compose, quiet=True)
                except session.SessionError as exc:
                    raise UserError(str(exc)) from None
                _, _, summary, _ = _bag_summary(ran.bag)
                summary['wall_time_s'] = ran.wall_time_s
                where = f'through the node graph, bag {ran.bag}'
            print(f"ran {name} with {kind.upper()} {where}: {summary['sim_time_s']:.0f} s simulated in "
                  f"{summary['wall_time_s']:.1f} s", flush=True)
            rows.append((sc, kind, summary))
    print()
    how = 'In-process runs' if args.in_process else 'Lockstep sessions through the node graph, evaluated from bags'
    print(f'{how}, reference scenarios (seed 1); errors e = p_b - p_bd.')
    print(comparison_table(rows))
    return 0

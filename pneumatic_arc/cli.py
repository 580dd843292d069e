"""``pneumatic-arc``: run scenarios in process, tune gains, identify the valve map, run the demo.

Errors a user can cause (a scenario file, a parameter, a path) print one sentence and exit 2.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import shlex
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from plant_sim.param_spec import ParameterError
from pneumatic_arc import __version__
from pneumatic_arc.bag import reader as bag_reader
from pneumatic_arc.bag.writer import BagError
from pneumatic_arc.control.area_map import AreaMap, AreaMapError
from pneumatic_arc.evaluation.metrics import summarize
from pneumatic_arc.evaluation.report import comparison_table
from pneumatic_arc.experiment import config as config_file
from pneumatic_arc.experiment import runner, scenario, tuning
from pneumatic_arc.experiment.trajectories import TrajectoryError
from pneumatic_arc.tables import TableError, write_columns_csv

USER_ERRORS = (BagError, TableError, scenario.ScenarioError, config_file.ConfigError, AreaMapError, ParameterError,
               TrajectoryError)
REFERENCE_SCENARIOS = ('step_moving', 'sine_moving')


class UserError(Exception):
    """A mistake in the command line; printed without a traceback."""


def _progress(label: str) -> Callable[[float], None]:
    def report(fraction: float) -> None:
        if sys.stderr.isatty():
            print(f'\r{label}: {fraction:4.0%}', end='' if fraction < 1 else '\n', file=sys.stderr, flush=True)
    return report


def _parse_sets(pairs: list[str]) -> dict[str, Any]:
    values: dict[str, Any] = {}
    for pair in pairs:
        if '=' not in pair:
            msg = f'--set takes name=value, not {pair!r}.'
            raise UserError(msg)
        name, text = pair.split('=', 1)
        lowered = text.strip().lower()
        if lowered in ('true', 'false'):
            values[name.strip()] = lowered == 'true'
            continue
        try:
            values[name.strip()] = int(text) if text.strip().lstrip('-').isdigit() else float(text)
        except ValueError:
            values[name.strip()] = text
    return values


def _summary(result: runner.RunResult) -> dict[str, Any]:
    sc = result.scenario
    m = summarize(result.data, start_s=sc.metrics_start_s, steady=sc.is_step(), motion=sc.motion_interval())
    return {'scenario': sc.name, 'controller': result.controller, 'seed': result.seed, **m,
            'sim_time_s': result.sim_time_s, 'wall_time_s': result.wall_time_s}


def _print_summary(s: dict[str, Any]) -> None:
    def kpa(v: float | None) -> str:
        return '-' if v is None else f'{v / 1000:.2f}'
    print(f"{s['scenario']} / {s['controller'].upper()} (seed {s['seed']}): "
          f"{s['sim_time_s']:.1f} s simulated in {s['wall_time_s']:.2f} s "
          f"({s['sim_time_s'] / s['wall_time_s']:.1f}x real time)")
    print(f"{'window':<10}{'max [kPa]':>11}{'mean [kPa]':>12}{'rms [kPa]':>11}{'steady [kPa]':>14}")
    for key in ('measured', 'true', 'moving'):
        w = s[key]
        if w is None:
            if key == 'true':
                print(f"{key:<10}{'n/a (a rig has no true pressure)':>34}")
            continue
        print(f"{key:<10}{kpa(w['max_abs_error_pa']):>11}{kpa(w['mean_abs_error_pa']):>12}"
              f"{kpa(w['rms_error_pa']):>11}{kpa(w['steady_state_error_pa']):>14}")
    travel = s.get('travel_achieved_m')
    print(f"control TV {s['control_tv_v_per_s']:.2f} V/s, saturated {s['saturated_fraction']:.1%}"
          + (f', travel achieved {travel * 1000:.0f} mm' if travel is not None else ''))


def _save_series(result: runner.RunResult, out: Path, summary: dict[str, Any]) -> None:
    out.mkdir(parents=True, exist_ok=True)
    stem = f'{result.scenario.name}_{result.controller}'
    write_columns_csv(out / f'{stem}.csv', result.data)
    (out / f'{stem}.json').write_text(json.dumps(summary, indent=2) + '\n')


def _load_area_map(path: str | None) -> AreaMap:
    return AreaMap.load(Path(path) if path else config_file.DEFAULT_AREA_MAP)


def cmd_simulate(args: argparse.Namespace) -> int:
    sc = scenario.load(args.scenario)
    cfg = config_file.load(Path(args.config) if args.config else config_file.session_file(args.controller))
    result = runner.run(sc, args.controller, seed=args.seed, config=cfg, area_map=_load_area_map(args.area_map),
                        overrides=_parse_sets(args.set), progress=None if args.json else _progress(sc.name))
    summary = _summary(result)
    if args.out:
        _save_series(result, Path(args.out), summary)
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        _print_summary(summary)
        if args.out:
            print(f'time series written to {args.out}/')
    return 0


def cmd_tune(args: argparse.Namespace) -> int:
    if args.budget < 1:
        msg = f'--budget must be at least 1, not {args.budget}.'
        raise UserError(msg)
    try:
        variants = [tuning.parse_variant(text) for text in args.plant_variant or []]
        scenarios = tuning.with_variants([scenario.load(p) for p in args.scenario], variants)
    except ParameterError as exc:
        raise UserError(str(exc)) from None
    cfg_path = Path(args.config) if args.config else config_file.session_file(args.controller)
    cfg = config_file.load(cfg_path)

    def report(n: int, trial: tuning.Trial, best: tuning.Trial) -> None:
        print(f'[{n:>3}/{args.budget}] cost {trial.cost:8.4f}  best {best.cost:8.4f}  '
              + ' '.join(f'{k}={v:.4g}' for k, v in best.values.items()), flush=True)

    trials = tuning.tune(args.controller, scenarios, cfg, budget=args.budget, seed=args.seed, jobs=args.jobs,
                         progress=report)
    best = min(trials, key=lambda t: t.cost)
    print(f'best cost {best.cost:.4f}: ' + ', '.join(f'{k} = {v:.6g}' for k, v in best.values.items()))
    if args.dry_run:
        return 0
    new = tuning.apply(cfg, args.controller, best.values)
    command = 'pneumatic-arc tune ' + ' '.join(shlex.quote(a) for a in sys.argv[2:])
    header_lines = [f'{args.controller.upper()} session parameters of pneumatic_arc {__version__} '
                    '(ROS 2 parameter file).',
                    'Values not searched by the command below are the dataclass defaults.']
    kept = [f'tuned {args.controller}: {command}  (cost {best.cost:.4f})']
    config_file.write(cfg_path, new, args.controller, '\n'.join(header_lines + kept))
    print(f'wrote {cfg_path}')
    return 0


def cmd_identify(args: argparse.Namespace) -> int:
    from plant_sim.flow_bench import sweep
    from plant_sim.params import PlantParams
    from pneumatic_arc.control import identification
    from pneumatic_arc.control.flow_model import FlowModelParams
    from pneumatic_arc.control.identification import fit_from_sweep

    if args.from_csv:
        u, q_in, q_out = identification.read_sweep_csv(Path(args.from_csv))
        p_test, p_amb, temp = args.test_pressure_pa, args.ambient_pressure_pa, args.temperature_k
        origin = f'Flow sweep measured on a rig ({args.from_csv}) at {p_test:.0f} Pa upstream'
    else:
        plant = scenario.load(args.scenario).plant if args.scenario else PlantParams()
        data = sweep(plant, np.round(np.linspace(0.0, 10.0, args.points), 6), rng=np.random.default_rng(args.seed))
        u, q_in, q_out = data.voltage_v, data.charging_flow_kg_s, data.discharging_flow_kg_s
        p_test, p_amb, temp = data.test_pressure_pa, data.ambient_pressure_pa, data.temperature_k
        origin = f'Flow sweep of the simulated valve at {p_test:.0f} Pa upstream, seed {args.seed}'
        if args.save_sweep:
            identification.write_sweep_csv(Path(args.save_sweep), u, q_in, q_out)
    amap = fit_from_sweep(u, q_in, q_out, test_pressure_pa=p_test, ambient_pressure_pa=p_amb, temperature_k=temp,
                          model=FlowModelParams())
    out = Path(args.out) if args.out else config_file.DEFAULT_AREA_MAP
    command = 'pneumatic-arc identify-valve ' + ' '.join(shlex.quote(a) for a in sys.argv[2:])
    amap.save(out, f'Effective throttling area A_e(u) per flow path (seed Fig. 2), fitted off line.\n'
                   f'Produced by: {command.strip()}\n'
                   f'{origin}, {len(u)} voltages.')
    if args.plot:
        from pneumatic_arc.control.flow_model import path_gain
        from pneumatic_arc.evaluation.figures import area_map_figure

        gain, _ = path_gain(p_test, p_amb, temp, FlowModelParams())
        area_map_figure(u, q_in / gain, q_out / gain, amap, Path(args.plot))
        print(f'fit plotted to {args.plot}')
    print(f'wrote {out}: {len(u)} points, A_in(10 V) = {amap.charging_area_m2[-1]:.3e} m^2, '
          f'A_out(0 V) = {amap.discharging_area_m2[0]:.3e} m^2')
    return 0


def cmd_identify_thermal(args: argparse.Namespace) -> int:
    from plant_sim.chamber_bench import ChamberTest, run_test
    from plant_sim.params import PlantParams
    from pneumatic_arc.control import thermal_identification as thermal

    tests: list[tuple[str, ChamberTest]] = []
    if args.from_csv:
        if args.volume_m3 is None or not args.volume_m3 > 0.0:
            msg = '--from-csv needs --volume-m3, the chamber volume of the tests [m^3], > 0.'
            raise UserError(msg)
        for name in args.from_csv:
            test = thermal.read_test_csv(Path(name), volume_m3=args.volume_m3,
                                         supply_temperature_k=args.temperature_k)
            tests.append((name, test))
        origin = f'Chamber tests measured on a rig: {", ".join(args.from_csv)}; V = {args.volume_m3:g} m^3.'
    else:
        plant = scenario.load(args.scenario).plant if args.scenario else PlantParams()
        low, high = args.low_pa, args.high_pa
        if not 0.0 < low < high < plant.supply_pressure_pa:
            msg = (f'need 0 < --low-pa < --high-pa < the supply pressure ({plant.supply_pressure_pa:.0f} Pa abs); '
                   f'got {low:g} and {high:g}.')
            raise UserError(msg)
        voltages_in = _voltages(args.charging_voltages, 5.0, 10.0)
        voltages_out = _voltages(args.discharging_voltages, 0.0, 5.0)
        for i, u in enumerate(voltages_in):
            tests.append((f'{u:.2f} V', run_test(plant, u, low, high, seed=args.seed + i)))
        for i, u in enumerate(voltages_out):
            tests.append((f'{u:.2f} V', run_test(plant, u, high, low, seed=args.seed + 100 + i)))
        origin = (f'Chamber B between {low:.0f} and {high:.0f} Pa abs; valve B at '
                  f'{", ".join(f"{u:g}" for u in voltages_in + voltages_out)} V; seed {args.seed}.')
        if args.save_tests:
            folder = Path(args.save_tests)
            folder.mkdir(parents=True, exist_ok=True)
            for label, test in tests:
                thermal.write_test_csv(folder / f'chamber_test_{label.replace(" ", "")}.csv', test)
            print(f'tests written to {folder} (the --from-csv format)')
    charging = [(label, t) for label, t in tests if t.delivered_mass_kg[-1] > 0.0]
    discharging = [(label, t) for label, t in tests if t.delivered_mass_kg[-1] <= 0.0]
    if not charging or not discharging:
        msg = 'need at least one charging and one discharging test (delivered mass rising and falling).'
        raise UserError(msg)
    try:
        model, fits = thermal.identify([t for _, t in charging], [t for _, t in discharging])
    except ValueError as exc:
        raise UserError(str(exc)) from None
    print('| path | test | from -> to [kPa] | duration [s] | a |')
    print('|---|---|---|---|---|')
    for (label, _), f, path in zip(charging + discharging, fits,
                                   ['charging'] * len(charging) + ['discharging'] * len(discharging), strict=True):
        print(f'| {path} | {label} | {f.start_pa / 1e3:.0f} -> {f.end_pa / 1e3:.0f} | '
              f'{f.duration_s:.3f} | {f.alpha:.3f} |')
    out = Path(args.out) if args.out else config_file.DEFAULT_FLOW_MODEL
    command = 'pneumatic-arc identify-thermal ' + ' '.join(shlex.quote(a) for a in sys.argv[2:])
    thermal.save(out, model, 'Polytropic factors a_in, a_out of Eq. (1), fitted to chamber tests at fixed volume.\n'
                             f'Produced by: {command.strip()}\n{origin}\n'
                             'The seed uses a_in = 1.4, a_out = 1.0; a (volume change) keeps the seed\'s 1.2.')
    if args.plot:
        from pneumatic_arc.evaluation.figures import thermal_figure

        thermal_figure([t for _, t in charging + discharging], fits, [label for label, _ in charging + discharging],
                       Path(args.plot))
        print(f'fits plotted to {args.plot}')
    print(f'wrote {out}: alpha_in = {model.alpha_in:.4f}, alpha_out = {model.alpha_out:.4f}')
    return 0


def _voltages(text: str, lo: float, hi: float) -> list[float]:
    """A list of valve voltages strictly inside (lo, hi) from "u1 u2 ..."."""
    try:
        values = [float(v) for v in text.replace(',', ' ').split()]
    except ValueError:
        values = []
    if not values or not all(lo < v < hi for v in values):
        msg = f'voltages {text!r}: give numbers between {lo:g} and {hi:g} V, e.g. "{(lo + hi) / 2:g}".'
        raise UserError(msg)
    return values


def _bag_summary(path: Path, rec: bag_reader.Recording | None = None
                 ) -> tuple[scenario.Scenario, str, dict[str, Any], bool]:
    """Metrics of a recorded session, with the scenario and controller the bag names."""
    from ruamel.yaml import YAML

    rec = rec if rec is not None else bag_reader.read(path)
    text = rec.custom_data.get('scenario')
    if text is None:
        msg = f'{path}: the bag has no scenario in its custom data; was it recorded by pneumatic_arc?'
        raise UserError(msg)
    sc = scenario.parse(YAML(typ='safe', pure=True).load(text), Path(rec.custom_data.get('scenario_file', str(path))))
    controller = rec.custom_data.get('controller', '?')
    m = summarize(rec.data, start_s=sc.metrics_start_s, steady=sc.is_step(), motion=sc.motion_interval())
    summary = {'scenario': sc.name, 'controller': controller, 'seed': sc.seed, **m,
               'sim_time_s': float(len(rec.data['time_s']) * sc.period_s), 'bag': str(path), 'partial': rec.partial,
               'missing_periods': rec.missing_periods}
    return sc, controller, summary, rec.partial


BRIDGE_PARAMETERS = ('command_timeout_s', 'safe_voltage_v', 'max_pressure_b_pa', 'overpressure_margin_pa',
                     'rig_silence_timeout_s', 'resend_timeout_s', 'clock_rate_hz', 'seed')
"""plant_node parameters a session may set (--bridge-param); the node checks the values."""


def cmd_experiment(args: argparse.Namespace) -> int:
    from pneumatic_arc.experiment import session
    from pneumatic_arc.realtime import RealtimeRequest

    try:
        RealtimeRequest(priority=args.realtime_priority)  # the nodes' own rule, checked before any starts
    except ValueError as exc:
        raise UserError(str(exc).replace('realtime_priority =', '--realtime-priority')) from None

    rig: dict[str, str] = {}
    if args.rig is not None:
        from pneumatic_arc.rig.udp import parse_address
        try:
            host, port = parse_address(args.rig)
        except ValueError as exc:
            raise UserError(f'--rig: {exc}.') from None
        rig = {'backend': 'udp', 'rig_address': f'udp://{host}:{port}'}
    for pair in args.bridge_param:
        name, sep, value = pair.partition('=')
        if not sep or not value:
            raise UserError(f'--bridge-param takes NAME=VALUE, not {pair!r}.')
        if name not in BRIDGE_PARAMETERS:
            known = ', '.join(BRIDGE_PARAMETERS)
            raise UserError(f'--bridge-param: {name!r} is not a bridge parameter; one of {known}.')
        # the bridge's parameters are floats but for the seed: 5 means 5.0 (ROS parameters are typed)
        rig[name] = f'{value}.0' if name != 'seed' and value.lstrip('-').isdigit() else value
    sc = scenario.load(args.scenario)
    stamp = time.strftime('%Y%m%d-%H%M%S')
    bag = Path(args.bag) if args.bag else Path('bags') / f'{sc.name}_{args.controller}_{stamp}'
    params = Path(args.config) if args.config else None
    print(f'session {sc.name} / {args.controller.upper()}: {args.mode}, '
          f'{"one process" if args.compose else "a process per node"}, '
          f'rig {rig.get("rig_address", "simulated in the bridge")}, bag {bag}', file=sys.stderr, flush=True)
    try:
        result = session.run_session(sc, args.controller, bag, params_file=params, mode=args.mode,
                                     compose=args.compose, quiet=args.quiet, plant_overrides=rig,
                                     respawn=(f'{args.controller}_node',) if args.respawn_controller else (),
                                     realtime=session.realtime_setup(args.realtime_priority, args.lock_memory))
    except session.SessionError as exc:
        raise UserError(str(exc)) from None
    _, _, summary, partial = _bag_summary(result.bag)
    summary['wall_time_s'] = result.wall_time_s
    summary['timing'] = result.stats
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        _print_summary(summary)
        t = result.stats
        if t.get('latency_p50_ms') is not None:
            print(f"timing: {t.get('real_time_factor', 0):.2f}x real time in the loop, sensor-to-command latency "
                  f"p50 {t['latency_p50_ms']:.2f} ms, p99 {t['latency_p99_ms']:.2f} ms, "
                  f"{t.get('missing_commands', 0)} periods without a fresh command, {t.get('overruns', 0)} overruns")
        cpu = {n: v for n, v in t.get('cpu_ms_per_period', {}).items() if v is not None}
        if cpu:
            print('CPU per period in steady state [ms]: ' + ', '.join(f'{n} {v:.3f}' for n, v in cpu.items()))
        if t.get('safe_state_periods') or t.get('overpressure_periods'):
            print(f"safety: {t.get('safe_state_periods', 0)} periods with both valves in the safe state (stale "
                  f"commands), {t.get('overpressure_periods', 0)} periods held or vented by the over-pressure limit")
        if t.get('restarts'):
            print('restarted: ' + ', '.join(f'{n} x{c}' for n, c in t['restarts'].items()))
        print(f'bag: {result.bag}' + (' (partial: the session was interrupted)' if partial or result.interrupted
                                      else ''))
    return 130 if result.interrupted else 0


def _rig_of(custom: dict[str, str]) -> str:
    """'<identity> over udp, realtime' for a bag of a rig session ('' for the in-process simulator)."""
    try:
        info = json.loads(custom.get('rig', '{}'))
    except ValueError:
        return ''
    if info.get('backend') != 'udp':
        return ''
    target = info.get('target') or {}
    return f"{target.get('identity', '?')} over udp at {info.get('address', '?')}, {info.get('mode', '?')}"


def cmd_evaluate(args: argparse.Namespace) -> int:
    from pneumatic_arc.evaluation import figures

    rows = []
    series = []
    notes = []
    for name in args.bag:
        rec = bag_reader.read(Path(name))
        sc, controller, summary, partial = _bag_summary(Path(name), rec)
        rows.append((sc, controller, summary))
        series.append(figures.Series(f'{controller.upper()}', sc.name, controller, rec.data))
        damaged = bool(rec.missing_periods or rec.unreadable_messages)
        note = f"{name}: {sc.name} / {controller.upper()}" + (
            ' (partial bag: the session ended early)' if partial and not damaged else '')
        rig = _rig_of(rec.custom_data)
        if rig:
            note += f' (rig: {rig})'
        if rec.custom_data.get('recovered') == 'true':
            note += f" (recovered by `bag repair` after a crash: {rec.custom_data.get('recovered_messages')} messages)"
        if damaged:
            lost = [f'{rec.unreadable_messages} unreadable message(s)'] if rec.unreadable_messages else []
            lost += [f'{rec.missing_periods} control periods without data'] if rec.missing_periods else []
            note += f' (the bag is damaged: {", ".join(lost)}; the metrics cover the rest)'
        notes.append(note)
        if args.json:
            print(json.dumps(summary, indent=2))
        else:
            print(note)
    table = comparison_table(rows)
    if not args.json:
        print(table)
    drawn: list[Path] = []
    if args.plots or args.report:
        out = Path(args.plots) if args.plots else Path(args.report).parent / 'figures'
        drawn = figures.draw(series, out)
        print(f'{len(drawn)} figures written to {out}/', file=sys.stderr)
    if args.report:
        figures.markdown_report(table, drawn, Path(args.report), notes)
        print(f'report written to {args.report}', file=sys.stderr)
    return 0


def cmd_replay(args: argparse.Namespace) -> int:
    from pneumatic_arc.experiment import replay

    rec = bag_reader.read(Path(args.bag))
    try:
        result = replay.replay(rec, _parse_sets(args.set))
    except replay.ReplayError as exc:
        raise UserError(str(exc)) from None
    changed = ', '.join(args.set) if args.set else 'none (the bag\'s own parameters)'
    print(f'replayed {args.bag} ({result.controller.upper()}, {len(rec.data["time_s"])} periods), overrides: {changed}')
    print(f"{'column':<26}{'max |replayed - recorded|':>28}")
    for name, value in result.max_abs_difference.items():
        print(f'{name:<26}{value:>28.6g}')
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        write_columns_csv(out / 'replay.csv', {'time_s': rec.data['time_s'], **result.data})
        print(f'replayed series written to {out}/replay.csv')
    return 0


def cmd_sweep(args: argparse.Namespace) -> int:
    from pneumatic_arc.experiment import sweep

    if args.variants < 1:
        msg = f'--variants must be at least 1, not {args.variants}.'
        raise UserError(msg)
    sc = scenario.load(args.scenario)
    print(f'{sc.name}: ARC and PID on {args.variants} plants drawn from '
          + ', '.join(f'{k} {lo:g}..{hi:g}' for k, (lo, hi) in sweep.RANGES.items()), flush=True)
    outcomes = sweep.sweep(sc, args.variants, seed=args.seed, jobs=args.jobs)
    print(f"{'controller':<11}{'stable':>8}{'unstable':>10}{'max: median':>13}{'p90':>8}{'worst':>8}"
          f"{'mean: median':>14}{'p90':>8}{'worst':>8}   [kPa, true pressure]")
    summary = {}
    for kind in ('arc', 'pid'):
        s = sweep.statistics(outcomes, kind)
        summary[kind] = s
        cells = [f"{s.get(f'true_{m}_pa_{q}', float('nan')) / 1e3:8.2f}" for m in ('max', 'mean')
                 for q in ('median', 'p90', 'worst')]
        print(f"{kind.upper():<11}{s['runs'] - s['unstable']:>8}{s['unstable']:>10}{cells[0]:>13}{cells[1]}{cells[2]}"
              f"{cells[3]:>14}{cells[4]}{cells[5]}")
    for o in outcomes:
        if not o.stable:
            print(f'unstable: variant {o.variant}, {o.controller.upper()}, true max {o.true_max_pa / 1e3:.1f} kPa, '
                  + ', '.join(f'{k}={v:.4g}' for k, v in o.plant.items()))
    print(f'ARC ahead of PID on the true peak error in {sweep.arc_ahead(outcomes)} of {args.variants} plants')
    if args.plot:
        from pneumatic_arc.evaluation.figures import sweep_histogram
        sweep_histogram(outcomes, Path(args.plot), sc.name)
        print(f'histogram written to {args.plot}')
    if args.json:
        print(json.dumps({'scenario': sc.name, 'variants': args.variants, 'seed': args.seed, 'statistics': summary,
                          'runs': [dataclasses.asdict(o) for o in outcomes]}, indent=2))
    return 0


def cmd_bag_repair(args: argparse.Namespace) -> int:
    from pneumatic_arc.bag.repair import repair

    result = repair(Path(args.bag))
    if not result.repaired:
        print(f'{result.bag}: {result.reason}')
        return 0
    print(f'{result.bag}: rebuilt from {result.messages} messages up to bag time {result.last_stamp_ns / 1e9:.3f} s '
          f'({result.reason}); the original file is kept as *.mcap.crashed')
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    """Both reference scenarios with ARC and PID: sessions through the node graph (default) or in process."""
    from pneumatic_arc.experiment import session

    root = config_file.SCENARIO_DIR
    out = Path(args.bags) / time.strftime('demo_%Y%m%d-%H%M%S')
    rows = []
    for name in REFERENCE_SCENARIOS:
        sc = scenario.load(root / f'{name}.yaml')
        for kind in ('arc', 'pid'):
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


def cmd_rig_target(args: argparse.Namespace) -> int:
    import socket

    from pneumatic_arc.rig.target import ReferenceTarget, TargetConfig, write_stats
    from pneumatic_arc.rig.udp import parse_address

    try:
        host, port = parse_address(args.listen, any_port=True)
    except ValueError as exc:
        raise UserError(f'--listen: {exc}.') from None
    try:
        config = TargetConfig(mode=args.mode, watchdog_ms=args.watchdog_ms, max_pressure_pa=args.max_pressure_pa,
                              seed=args.seed)
    except ValueError as exc:
        raise UserError(f'{exc}.') from None
    sc = scenario.load(args.scenario)
    stats_path = Path(args.stats) if args.stats else None
    if stats_path is not None and not stats_path.parent.is_dir():
        raise UserError(f'--stats: the directory {stats_path.parent} does not exist.')
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
    try:
        sock.bind((host, port))
    except OSError as exc:
        raise UserError(f'cannot listen on {host}:{port}: {exc.strerror}.') from None
    if args.realtime_priority:
        from pneumatic_arc.realtime import RealtimeRequest, set_up
        try:
            report = set_up(RealtimeRequest(priority=args.realtime_priority, lock_memory=True))
        except ValueError as exc:
            raise UserError(str(exc).replace('realtime_priority =', '--realtime-priority')) from None
        for what in report.refused:
            print(f'rig-target: real-time set-up refused, carrying on without it: {what}', file=sys.stderr)
    bound_host, bound_port = sock.getsockname()[:2]
    print(f'rig-target: listening on udp://{bound_host}:{bound_port} ({sc.name}, {sc.steps} periods of '
          f'{sc.period_s * 1e3:g} ms, {args.mode}, watchdog up to {args.watchdog_ms} ms)', flush=True)
    target = ReferenceTarget(sc, sock, config)
    try:
        stats = target.serve()
    except KeyboardInterrupt:
        stats = target.finish()
        stats['end'] = 'interrupted'
    finally:
        sock.close()
    if stats_path is not None:
        write_stats(stats, stats_path)
    print(f"rig-target: session {stats['end']}: {stats['periods']} periods, {stats['commands_applied']} commands "
          f"applied, {stats['missed_periods']} missed, {stats['safe_state_periods']} in the safe state, "
          f"{stats['watchdog_trips']} watchdog trips, {stats['bad_datagrams']} bad datagrams", flush=True)
    return {'finished': 0, 'stopped': 0, 'interrupted': 130}.get(stats['end'], 1)


def build_parser() -> argparse.ArgumentParser:
    from plant_sim.params import PlantParams

    rig = PlantParams()  # the rig's defaults, for options that describe a rig
    parser = argparse.ArgumentParser(prog='pneumatic-arc', description=__doc__)
    parser.add_argument('--version', action='version', version=f'pneumatic_arc {__version__}')
    sub = parser.add_subparsers(dest='command', required=True)

    sim = sub.add_parser('simulate', help='run one scenario in process and print its metrics')
    sim.add_argument('scenario', help='scenario YAML file')
    sim.add_argument('--controller', choices=('arc', 'pid'), required=True)
    sim.add_argument('--seed', type=int, help='noise seed (default: the scenario\'s)')
    sim.add_argument('--out', help='directory for the time series (CSV) and metrics (JSON)')
    sim.add_argument('--json', action='store_true', help='print the metrics as one JSON object')
    sim.add_argument('--config', help='parameter file (default: config/<controller>.yaml)')
    sim.add_argument('--area-map', help='valve area map (default: config/valve_area_map.yaml)')
    sim.add_argument('--set', action='append', default=[], metavar='NAME=VALUE',
                     help='override one controller parameter (repeatable)')
    sim.set_defaults(func=cmd_simulate)

    tune = sub.add_parser('tune', help='search controller gains (same procedure for ARC and PID)')
    tune.add_argument('scenario', nargs='+', help='scenario YAML files to tune on')
    tune.add_argument('--controller', choices=('arc', 'pid'), required=True)
    tune.add_argument('--budget', type=int, required=True, help='number of candidates evaluated')
    tune.add_argument('--seed', type=int, default=0, help='seed of the search')
    tune.add_argument('--jobs', type=int, default=2, help='parallel worker processes')
    tune.add_argument('--config', help='parameter file to update (default: config/<controller>.yaml)')
    tune.add_argument('--dry-run', action='store_true', help='print the best gains, write nothing')
    tune.add_argument('--plant-variant', action='append', metavar='KEY=VALUE[,KEY=VALUE]',
                      help='also score every scenario on its plant with these changes (repeatable), '
                           'e.g. valve_area_scale=0.75: the cost averages over all of them')
    tune.set_defaults(func=cmd_tune)

    ident = sub.add_parser('identify-valve', help='fit the valve area map A_e(u) from a simulated flow sweep')
    ident.add_argument('--scenario', help='take the plant from this scenario (default: plant defaults)')
    ident.add_argument('--points', type=int, default=201, help='voltages in the sweep over 0..10 V')
    ident.add_argument('--seed', type=int, default=0, help='seed of the flow meter noise')
    ident.add_argument('--out', help='map file to write (default: config/valve_area_map.yaml)')
    ident.add_argument('--from-csv', help='measured sweep of a real valve: voltage_v,charging_flow_kg_s,'
                                          'discharging_flow_kg_s')
    ident.add_argument('--test-pressure-pa', type=float, default=rig.supply_pressure_pa,
                       help='with --from-csv: upstream pressure of the sweep [Pa abs]')
    ident.add_argument('--ambient-pressure-pa', type=float, default=rig.ambient_pressure_pa,
                       help='with --from-csv: downstream (exhaust) pressure [Pa abs]')
    ident.add_argument('--temperature-k', type=float, default=rig.ambient_temperature_k,
                       help='with --from-csv: upstream temperature [K]')
    ident.add_argument('--save-sweep', help='write the simulated sweep as CSV (the --from-csv format)')
    ident.add_argument('--plot', help='PNG of the measured areas and the fitted map')
    ident.set_defaults(func=cmd_identify)

    therm = sub.add_parser('identify-thermal',
                           help='fit the polytropic factors a_in, a_out of Eq. (1) from simulated chamber tests')
    therm.add_argument('--scenario', help='take the plant from this scenario (default: plant defaults)')
    therm.add_argument('--low-pa', type=float, default=2.0e5, help='lower test pressure [Pa abs]')
    therm.add_argument('--high-pa', type=float, default=4.0e5, help='upper test pressure [Pa abs]')
    therm.add_argument('--charging-voltages', default='5.5 5.8 6.5', help='valve B voltages of the charging tests')
    therm.add_argument('--discharging-voltages', default='4.5 4.2 3.5',
                       help='valve B voltages of the discharging tests')
    therm.add_argument('--seed', type=int, default=0, help='seed of the sensor and flow meter noise')
    therm.add_argument('--out', help='file to write (default: config/flow_model.yaml)')
    therm.add_argument('--plot', help='PNG of pressure change against delivered mass with the fits')
    therm.add_argument('--from-csv', nargs='+', metavar='CSV',
                       help='chamber tests measured on a rig instead: time_s,pressure_pa,delivered_mass_kg')
    therm.add_argument('--volume-m3', type=float, help='with --from-csv: chamber volume of the tests [m^3]')
    therm.add_argument('--temperature-k', type=float, default=rig.ambient_temperature_k,
                       help='with --from-csv: supply temperature T_s [K]')
    therm.add_argument('--save-tests', metavar='DIR', help='write the simulated tests as CSV (the --from-csv format)')
    therm.set_defaults(func=cmd_identify_thermal)

    exp = sub.add_parser('experiment', help='run a session through the node graph, record it, evaluate the bag')
    exp.add_argument('scenario', help='scenario YAML file')
    exp.add_argument('--controller', choices=('arc', 'pid'), required=True)
    exp.add_argument('--mode', choices=('lockstep', 'realtime'), default='lockstep')
    exp.add_argument('--compose', action='store_true', help='all nodes in one process (faster, same result)')
    exp.add_argument('--bag', help='bag directory to create (default: bags/<scenario>_<controller>_<time>)')
    exp.add_argument('--config', help='parameter file (default: config/<controller>.yaml)')
    exp.add_argument('--json', action='store_true', help='print the metrics as one JSON object')
    exp.add_argument('--quiet', action='store_true', help='hide the nodes\' log output')
    exp.add_argument('--respawn-controller', action='store_true',
                     help='start the controller node again if it dies (it resumes from its parameters)')
    exp.add_argument('--realtime-priority', type=int, default=0, metavar='P',
                     help='SCHED_FIFO priority P for the rig side and the control chain (the recorder stays below '
                          'them); 0: the default scheduler')
    exp.add_argument('--lock-memory', action='store_true', help='mlockall every node process')
    exp.add_argument('--bridge-param', action='append', default=[], metavar='NAME=VALUE',
                     help='a parameter of the bridge (plant_node), e.g. max_pressure_b_pa=500000; repeatable')
    exp.add_argument('--rig', metavar='udp://HOST:PORT',
                     help='run a rig through its I/O target (docs/rig_protocol.md) instead of the simulator')
    exp.set_defaults(func=cmd_experiment)

    ev = sub.add_parser('evaluate', help='metrics of recorded session bags (no ROS needed)')
    ev.add_argument('bag', nargs='+', help='bag directories')
    ev.add_argument('--json', action='store_true', help='one JSON object per bag')
    ev.add_argument('--plots', help='directory for the PNG figures (seed Fig. 4-9, ARC estimates, innovation)')
    ev.add_argument('--report', help='Markdown report with the table and the figures')
    ev.set_defaults(func=cmd_evaluate)

    rep = sub.add_parser('replay', help='re-run the Kalman filter and the controller on a bag\'s recorded inputs')
    rep.add_argument('bag', help='bag directory')
    rep.add_argument('--set', action='append', default=[], metavar='NAME=VALUE',
                     help='change one Kalman or controller parameter (repeatable)')
    rep.add_argument('--out', help='directory for the replayed series (CSV)')
    rep.set_defaults(func=cmd_replay)

    sw = sub.add_parser('sweep', help='ARC and PID over many plants drawn around the scenario\'s')
    sw.add_argument('scenario', help='scenario YAML file')
    sw.add_argument('--variants', type=int, required=True, help='number of plants to draw')
    sw.add_argument('--jobs', type=int, default=2, help='parallel worker processes')
    sw.add_argument('--seed', type=int, default=0, help='seed of the draw')
    sw.add_argument('--plot', help='histogram PNG of the true peak errors')
    sw.add_argument('--json', action='store_true', help='also print every run as JSON')
    sw.set_defaults(func=cmd_sweep)

    bag = sub.add_parser('bag', help='bag maintenance')
    bag_sub = bag.add_subparsers(dest='bag_command', required=True)
    rep_bag = bag_sub.add_parser('repair', help='rebuild index and metadata of a bag a crash left incomplete')
    rep_bag.add_argument('bag', help='bag directory')
    rep_bag.set_defaults(func=cmd_bag_repair)

    tgt = sub.add_parser('rig-target', help='serve the simulator behind the rig protocol (a reference I/O target)')
    tgt.add_argument('scenario', help='scenario YAML file: the plant, the period and the number of periods')
    tgt.add_argument('--listen', default='127.0.0.1:5800', metavar='HOST:PORT',
                     help='UDP address to serve (port 0: any free port; the address is printed)')
    tgt.add_argument('--mode', choices=('lockstep', 'realtime'), default='realtime')
    tgt.add_argument('--watchdog-ms', type=int, default=50, metavar='MS',
                     help='longest watchdog accepted from the bridge: no valid command for this long, safe state')
    tgt.add_argument('--max-pressure-pa', type=float, default=9.0e5,
                     help='the target\'s own hard limit on either chamber [Pa abs]: above it the valve vents')
    tgt.add_argument('--seed', type=int, default=-1, help='noise seed (default: the scenario\'s)')
    tgt.add_argument('--stats', metavar='FILE', help='write the session\'s statistics here (JSON)')
    tgt.add_argument('--realtime-priority', type=int, default=0, metavar='P',
                     help='SCHED_FIFO priority of the target\'s loop (1-98, needs root), memory locked; 0: off')
    tgt.set_defaults(func=cmd_rig_target)

    demo = sub.add_parser('demo', help='the reference scenarios with ARC and PID, beside the seed\'s results')
    demo.add_argument('--bags', default='bags', help='where the four bags go (default: bags/)')
    demo.add_argument('--compose', action='store_true', help='all nodes of a session in one process')
    demo.add_argument('--in-process', action='store_true', help='skip ROS: run the core loop in this process')
    demo.set_defaults(func=cmd_demo)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except (UserError, *USER_ERRORS) as exc:
        print(f'pneumatic-arc: error: {exc}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print('pneumatic-arc: interrupted', file=sys.stderr)
        return 130


if __name__ == '__main__':
    raise SystemExit(main())

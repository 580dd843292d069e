"""Shared by the commands: the user error, progress lines, run summaries, a bag's metrics."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from plant_sim.param_spec import ParameterError
from pneumatic_arc import paths, strict_json
from pneumatic_arc.assignments import read_assignment
from pneumatic_arc.bag import reader as bag_reader
from pneumatic_arc.bag.provenance import provenance
from pneumatic_arc.bag.writer import BagError
from pneumatic_arc.control import registry
from pneumatic_arc.control.area_map import AreaMap, AreaMapError
from pneumatic_arc.evaluation.metrics import summarize_scenario
from pneumatic_arc.evaluation.motion_metrics import summarize_motion
from pneumatic_arc.experiment import config as config_file
from pneumatic_arc.experiment import engine, runner, scenario, tuning
from pneumatic_arc.experiment.live_changes import live_changes
from pneumatic_arc.experiment.trajectories import TrajectoryError
from pneumatic_arc.tables import TableError, write_columns_csv

USER_ERRORS = (engine.ClusterError, BagError, TableError, scenario.ScenarioError, config_file.ConfigError,
               AreaMapError, ParameterError, TrajectoryError, registry.ControllerError)


REFERENCE_SCENARIOS = ('step_moving', 'sine_moving')


class UserError(Exception):
    """A mistake in the command line; printed without a traceback."""


def add_controller_options(parser: argparse.ArgumentParser, *, motion: bool = True) -> None:
    """``--controller`` (valve B's, required) and, with ``motion``, ``--motion`` (valve A's): names of the
    registry (:mod:`pneumatic_arc.control.registry`). Without ``motion``, ``--controller`` names the one
    controller a command works on, one :data:`tuning.SEARCH_SPACE` searches (``tune``)."""
    if not motion:
        parser.add_argument('--controller', choices=tuple(tuning.SEARCH_SPACE),
                            required=True, help="the controller: chamber B's pressure (valve B) or the carriage's "
                                                'motion (valve A; chamber B then runs its shipped ARC)')
        return
    parser.add_argument('--controller', choices=registry.names('b'), required=True,
                        help="valve B's controller: chamber B's pressure")
    parser.add_argument('--motion', choices=registry.names('a'), default=runner.DEFAULT_MOTION,
                        help="valve A's controller: the carriage's motion (default: %(default)s)")
    parser.add_argument('--motion-config', metavar='FILE',
                        help="valve A's controller's parameter file (default: its shipped <motion>.yaml in the "
                             "package's config directory, where there is one)")


def session_config(args: argparse.Namespace) -> config_file.ControllerConfig:
    """The parameters a command's run takes: ``--config`` (or valve B's controller's shipped file), then
    ``--motion-config`` (or valve A's controller's shipped file, where there is one)."""
    check_config_options(args)
    files = [Path(args.config) if args.config else config_file.session_file(args.controller)]
    motion = Path(args.motion_config) if args.motion_config else config_file.session_file(args.motion)
    if args.motion_config or motion.exists():
        files.append(motion)
    return config_file.load_files(files)


def check_config_options(args: argparse.Namespace) -> None:
    """``--config`` and ``--motion-config`` each hold a section for the controller they are given to
    (:func:`config_file.check_gives`)."""
    if args.config:
        config_file.check_gives(Path(args.config), args.controller, '--config')
    if args.motion_config:
        config_file.check_gives(Path(args.motion_config), args.motion, '--motion-config')


def output_file(given: str | None, shipped: Path, flag: str, *, hint: str = '') -> Path:
    """Where a command writes its result: ``given``, else the shipped file, but only when running
    from a checkout. From an install the shipped file is the installed copy, which the next build
    replaces: refuse, before any work, so an hour of identification or tuning is never lost."""
    if given:
        return Path(given)
    if not paths.from_checkout():
        msg = (f'the default output {shipped} is the installed copy, which the next build replaces; pass '
               f'{flag} FILE (your checkout\'s config/{shipped.name}, or a file of your own) to say where the '
               f'result goes{hint}.')
        raise UserError(msg)
    return shipped


def _progress(label: str) -> Callable[[float], None]:
    def report(fraction: float) -> None:
        if sys.stderr.isatty():
            print(f'\r{label}: {fraction:4.0%}', end='' if fraction < 1 else '\n', file=sys.stderr, flush=True)
    return report


def _parse_sets(pairs: list[str], option: str = '--set') -> dict[str, Any]:
    """``--set NAME=VALUE`` items, each value read as YAML 1.2 (:mod:`pneumatic_arc.assignments`)."""
    return dict(read_assignment(pair, option) for pair in pairs)


def run_overrides(args: argparse.Namespace) -> tuple[dict[str, Any], dict[str, Any]]:
    """``--set`` (valve B's controller) and ``--set-motion`` (valve A's) of a run, each name checked
    against its controller before any run (:func:`runner.check_override_names`)."""
    valve_b, valve_a = _parse_sets(args.set), _parse_sets(args.set_motion, '--set-motion')
    runner.check_override_names(list(valve_b), 'b', args.controller, args.motion)
    runner.check_override_names(list(valve_a), 'a', args.motion, args.controller)
    return valve_b, valve_a


def _summary(result: runner.RunResult) -> dict[str, Any]:
    sc = result.scenario
    m = summarize_scenario(result.data, sc)
    return {'scenario': sc.name, 'controller': result.controller, 'motion_controller': result.motion_controller,
            'seed': result.seed, **m, **summarize_motion(result.data, sc),
            'sim_time_s': result.sim_time_s, 'wall_time_s': result.wall_time_s}


def speed_line(s: dict[str, Any], *, session: bool = False) -> str:
    """The summary's first line: simulated time against wall time; a ``session``'s wall time is the
    whole session's, start-up and shut-down of its nodes included (its loop alone: the timing line)."""
    head = f"{s['scenario']} / {s['controller'].upper()} (seed {s['seed']}): {s['sim_time_s']:.1f} s simulated"
    factor = s['sim_time_s'] / s['wall_time_s']
    if session:
        return (f"{head}; the whole session took {s['wall_time_s']:.2f} s of wall time, start-up and shut-down "
                f"included ({factor:.1f}x real time)")
    return f"{head} in {s['wall_time_s']:.2f} s ({factor:.1f}x real time)"


def _print_summary(s: dict[str, Any], *, session: bool = False) -> None:
    def kpa(v: float | None) -> str:
        return '-' if v is None else f'{v / 1000:.2f}'
    print(speed_line(s, session=session))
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
    _print_motion(s)


def _print_motion(s: dict[str, Any]) -> None:
    """The position and stiffness blocks of a summary, where it has them."""
    position, stiffness = s.get('position'), s.get('stiffness')
    if position is not None:
        print(f"{'position':<10}{'max [mm]':>11}{'mean [mm]':>12}{'rms [mm]':>11}   valve A "
              f"({s.get('motion_controller', '?')}): TV {position['control_tv_v_per_s']:.2f} V/s, saturated "
              f"{position['saturated_fraction']:.1%}")
        for key in ('measured', 'true'):
            w = position[key]
            if w is not None:
                print(f"{key:<10}{w['max_abs_error_m'] * 1e3:>11.3f}{w['mean_abs_error_m'] * 1e3:>12.4f}"
                      f"{w['rms_error_m'] * 1e3:>11.4f}")
        if position['clamped_periods']:
            print(f"warning: the motion reference was clamped to the software end positions in "
                  f"{position['clamped_periods']} periods")
        for i, mv in enumerate(position['moves']):
            def um(v: float | None) -> str:
                return '-' if v is None else f'{v * 1e6:.1f} µm'

            def sec(v: float | None) -> str:
                return '-' if v is None else f'{v:.3f} s'

            print(f"move {i + 1} to {mv['target_m']:.3f} m: overshoot {um(mv['overshoot_m'])}, settling "
                  f"{sec(mv['settling_time_s'])}, final error {um(mv['final_error_m'])}, peak to peak at rest "
                  f"{um(mv['peak_to_peak_m'])}, motion complete after {sec(mv['motion_complete_s'])}")
    if stiffness is not None and stiffness.get('true') is not None:
        k = stiffness['true']
        print(f"stiffness (true): max |k - k_d| {k['max_abs_error_n_per_m']:.0f} N/m, mean "
              f"{k['mean_abs_error_n_per_m']:.0f} N/m ({k['mean_relative_error']:.1%} of k_d)")


def series_stem(scenario_name: str, controller: str, motion: str) -> str:
    """The name of a run's files: ``<scenario>_<controller>``, and ``_<motion>`` after it where valve A
    runs in closed loop, so runs of two motion controllers to one directory keep apart."""
    closed = registry.spec(motion, 'a').closed_loop_motion
    return f'{scenario_name}_{controller}' + (f'_{motion}' if closed else '')


def _save_series(result: runner.RunResult, out: Path, summary: dict[str, Any]) -> None:
    out.mkdir(parents=True, exist_ok=True)
    stem = series_stem(result.scenario.name, result.controller, result.motion_controller)
    write_columns_csv(out / f'{stem}.csv', result.data)
    (out / f'{stem}.json').write_text(strict_json.dumps(summary, indent=2) + '\n')


def _load_area_map(path: str | None) -> AreaMap:
    return AreaMap.load(Path(path) if path else config_file.DEFAULT_AREA_MAP)


def _bag_summary(path: Path, rec: bag_reader.Recording | None = None
                 ) -> tuple[scenario.Scenario, str, dict[str, Any], bool]:
    """Metrics of a recorded session, with the scenario and controller the bag names."""
    rec = rec if rec is not None else bag_reader.read(path)
    text = rec.custom_data.get('scenario')
    if text is None:
        msg = f'{path}: the bag has no scenario in its custom data; was it recorded by pneumatic_arc?'
        raise UserError(msg)
    sc = scenario.parse_text(text, Path(rec.custom_data.get('scenario_file', str(path))))
    controller = rec.custom_data.get('controller', '?')
    m = {**summarize_scenario(rec.data, sc), **summarize_motion(rec.data, sc)}
    changes = live_changes(rec.custom_data, rec.parameter_updates)
    motion = rec.custom_data.get('motion_controller', runner.DEFAULT_MOTION)
    summary = {'scenario': sc.name, 'controller': controller, 'motion_controller': motion, 'seed': sc.seed, **m,
               'sim_time_s': float(len(rec.data['time_s']) * sc.period_s), 'bag': str(path), 'partial': rec.partial,
               'missing_periods': rec.missing_periods, 'unsampled_periods': rec.unsampled_periods,
               'made': provenance(rec.custom_data).as_dict(),
               'parameter_changes': [c.as_dict() for c in changes]}
    return sc, controller, summary, rec.partial

"""The command line with valve A in closed loop: which parameter files, references and names a run takes."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from pneumatic_arc.cli.main import main
from pneumatic_arc.experiment import session, sweep

ROOT = Path(__file__).resolve().parents[1]
POINTS = ROOT / 'config' / 'scenarios' / 'motion_points.yaml'


def points_scenario(tmp_path: Path) -> Path:
    """A copy of motion_points (point-to-point moves) in ``tmp_path``."""
    path = tmp_path / 'points.yaml'
    path.write_text(POINTS.read_text())
    return path


def refuse_sessions(monkeypatch: pytest.MonkeyPatch) -> list[object]:
    """Record any session a command starts (none should)."""
    started: list[object] = []

    def run_session(*args: object, **kwargs: object) -> Any:
        started.append(args)
        raise AssertionError('a session started')

    monkeypatch.setattr(session, 'run_session', run_session)
    return started


# --- a parameter file without the section of the controller it is given to ---

@pytest.mark.parametrize(('option', 'controller', 'given', 'lacks', 'has'), [
    ('--motion-config', 'motion_arc', 'config/arc.yaml', 'motion_arc_node', 'arc_node, kalman_node'),
    ('--motion-config', 'motion_pid', 'only_kalman', 'motion_pid_node', 'kalman_node'),
    ('--config', 'arc', 'config/motion_arc.yaml', 'arc_node', 'motion_arc_node, kalman_node'),
])
@pytest.mark.parametrize('command', ['simulate', 'experiment'])
def test_a_parameter_file_without_the_controllers_section_is_refused_before_any_run(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch, command: str,
        option: str, controller: str, given: str, lacks: str, has: str) -> None:
    """Exit 2, one sentence naming the file, the section it lacks and the ones it has; nothing runs."""
    if given == 'only_kalman':
        path = tmp_path / 'only_kalman.yaml'
        path.write_text('kalman_node:\n  ros__parameters:\n    position_noise_m: 5.0e-6\n')
    else:
        path = ROOT / given
    started = refuse_sessions(monkeypatch)
    out = tmp_path / 'out'
    motion = controller if option == '--motion-config' else 'motion_arc'
    extra = ['--out', str(out)] if command == 'simulate' else ['--bag', str(tmp_path / 'bag')]
    valve_b = 'arc' if option == '--motion-config' else controller
    argv = [command, str(points_scenario(tmp_path)), '--controller', valve_b, '--motion', motion, option, str(path),
            *extra]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and 'Traceback' not in err
    assert f'{path}: {option} gives {controller} its parameters, but the file has no {lacks} section (it has {has})' \
        in err
    assert not started and not out.exists() and not (tmp_path / 'bag').exists()


# --- a position reference with the open loop ---

@pytest.mark.parametrize('command', ['simulate', 'experiment', 'sweep', 'tune'])
def test_a_position_reference_with_the_open_loop_is_refused_before_any_run(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch, command: str) -> None:
    """``points`` under ``--motion open_loop`` (or tune's valve B search, which runs the open loop):
    exit 2, one sentence naming the file, before any run or node."""
    from pneumatic_arc.experiment import optuna_search

    path = points_scenario(tmp_path)
    started = refuse_sessions(monkeypatch)

    def record(*args: object, **kwargs: object) -> list[object]:
        started.append(args)
        return []

    monkeypatch.setattr(sweep, 'sweep', record)
    monkeypatch.setattr(optuna_search, 'tune', record)
    out = tmp_path / 'out'
    argv = {'simulate': ['simulate', str(path), '--controller', 'arc', '--motion', 'open_loop', '--out', str(out)],
            'experiment': ['experiment', str(path), '--controller', 'arc', '--motion', 'open_loop',
                           '--bag', str(tmp_path / 'bag')],
            'sweep': ['sweep', str(path), '--variants', '1', '--jobs', '1', '--controller', 'arc',
                      '--motion', 'open_loop'],
            'tune': ['tune', str(path), '--controller', 'arc', '--budget', '1', '--jobs', '1', '--dry-run']}[command]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert f'{path}: motion type points is a position reference, which only a closed-loop controller of valve A ' \
           'follows (motion_arc or motion_pid)' in err
    assert 'Traceback' not in err and not started and not out.exists()


# --- the names of a run's files ---

def test_runs_of_two_motion_controllers_to_one_directory_keep_both(tmp_path: Path,
                                                                   capsys: pytest.CaptureFixture[str]) -> None:
    """``simulate --out`` names its files after both controllers where valve A runs in closed loop:
    the second motion controller's run leaves the first's table as it was; the open loop's names stay."""
    out = tmp_path / 'out'
    for motion in ('motion_arc', 'motion_pid'):
        assert main(['simulate', str(POINTS), '--controller', 'arc', '--motion', motion, '--out', str(out)]) == 0
        if motion == 'motion_arc':
            first = (out / 'motion_points_arc_motion_arc.csv').read_bytes()
    assert (out / 'motion_points_arc_motion_arc.csv').read_bytes() == first
    assert sorted(p.name for p in out.iterdir()) == [
        'motion_points_arc_motion_arc.csv', 'motion_points_arc_motion_arc.json',
        'motion_points_arc_motion_pid.csv', 'motion_points_arc_motion_pid.json']
    sine = ROOT / 'config' / 'scenarios' / 'sine_moving.yaml'
    assert main(['simulate', str(sine), '--controller', 'arc', '--out', str(tmp_path / 'open')]) == 0
    assert sorted(p.name for p in (tmp_path / 'open').iterdir()) == ['sine_moving_arc.csv', 'sine_moving_arc.json']
    capsys.readouterr()


# --- overrides of valve A's controller ---

def test_set_motion_overrides_valve_a_and_set_points_a_name_of_valve_a_to_it(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """``--set-motion NAME=VALUE`` runs valve A's controller with that value (the run equals one whose
    --motion-config file sets it); ``--set`` of a name of valve A's controller is refused in one
    sentence naming both nodes and the option that takes it, and the reverse the same."""
    import json

    from pneumatic_arc.experiment import config as config_file

    gain = config_file.load(ROOT / 'config' / 'motion_arc.yaml').motion_arc.position_gain_per_s
    changed = 0.5 * gain
    text = (ROOT / 'config' / 'motion_arc.yaml').read_text()
    own = tmp_path / 'motion_arc.yaml'
    own.write_text(text.replace(f'position_gain_per_s: {gain!r}', f'position_gain_per_s: {changed!r}', 1))
    assert own.read_text() != text
    base = ['simulate', str(POINTS), '--controller', 'arc', '--motion', 'motion_arc', '--json']

    def position_errors(*extra: str) -> tuple[float, float]:
        assert main([*base, *extra]) == 0
        true = json.loads(capsys.readouterr().out)['position']['true']
        return true['max_abs_error_m'], true['mean_abs_error_m']

    by_option = position_errors('--set-motion', f'position_gain_per_s={changed!r}')
    assert by_option == position_errors('--motion-config', str(own))
    assert by_option != position_errors()
    assert main([*base, '--set', 'position_gain_per_s=20']) == 2
    err = capsys.readouterr().err
    assert ("--set position_gain_per_s: not a parameter of arc_node (valve B's arc); it is one of motion_arc_node "
            "(valve A's motion_arc): give it with --set-motion position_gain_per_s=VALUE.") in err
    assert main([*base, '--set-motion', 'k_p_per_s=20.0']) == 2
    assert "--set-motion k_p_per_s: not a parameter of motion_arc_node (valve A's motion_arc); it is one of " \
           "arc_node (valve B's arc): give it with --set k_p_per_s=VALUE." in capsys.readouterr().err


# --- valve A's own area map and flow model ---

def with_files(source: Path, dest: Path, section: str, **files: Path) -> Path:
    """``source`` with ``key: path`` lines of ``files`` first in ``section``'s parameters."""
    head = f'{section}:\n  ros__parameters:\n'
    text = source.read_text()
    assert head in text
    dest.write_text(text.replace(head, head + ''.join(f'    {k}: {v}\n' for k, v in files.items()), 1))
    return dest


def test_a_motion_file_gives_valve_a_its_own_area_map(tmp_path: Path) -> None:
    """``area_map_file`` in the motion file's ``motion_arc_node`` section is valve A's map alone: the
    run equals one whose run-wide map (``--area-map``) is that map while valve B's controller and the
    Kalman filter name the shipped map in their sections; a map that is not there is refused."""
    import numpy as np

    from pneumatic_arc.control.area_map import AreaMap, AreaMapError
    from pneumatic_arc.experiment import config as config_file
    from pneumatic_arc.experiment import runner, scenario

    shipped = AreaMap.load(config_file.DEFAULT_AREA_MAP)
    scaled = tmp_path / 'scaled_map.yaml'
    AreaMap(shipped.voltage_v, 0.7 * shipped.charging_area_m2, 0.7 * shipped.discharging_area_m2).save(scaled, 'test')
    motion = with_files(ROOT / 'config' / 'motion_arc.yaml', tmp_path / 'motion.yaml', 'motion_arc_node',
                        area_map_file=scaled)
    arc = with_files(ROOT / 'config' / 'arc.yaml', tmp_path / 'arc.yaml', 'arc_node',
                     area_map_file=config_file.DEFAULT_AREA_MAP)
    arc = with_files(arc, tmp_path / 'arc_kalman.yaml', 'kalman_node', area_map_file=config_file.DEFAULT_AREA_MAP)
    sc = scenario.load(POINTS)
    own = runner.run(sc, 'arc', motion='motion_arc',
                     config=config_file.load_files([ROOT / 'config' / 'arc.yaml', motion]))
    run_wide = runner.run(sc, 'arc', motion='motion_arc', area_map=AreaMap.load(scaled),
                          config=config_file.load_files([arc, ROOT / 'config' / 'motion_arc.yaml']))
    default = runner.run(sc, 'arc', motion='motion_arc', config=config_file.load_session('arc', 'motion_arc'))
    assert np.array_equal(own.data['u_a_v'], run_wide.data['u_a_v'])
    assert np.array_equal(own.data['u_b_v'], run_wide.data['u_b_v'])
    assert not np.array_equal(own.data['u_a_v'], default.data['u_a_v'])
    missing = with_files(ROOT / 'config' / 'motion_arc.yaml', tmp_path / 'missing.yaml', 'motion_arc_node',
                         area_map_file=tmp_path / 'nowhere.yaml')
    with pytest.raises(AreaMapError, match=f'area map {tmp_path / "nowhere.yaml"} does not exist'):
        runner.run(sc, 'arc', motion='motion_arc', config=config_file.load_files([ROOT / 'config' / 'arc.yaml',
                                                                                   missing]))


def test_a_tuned_file_keeps_the_model_files_it_named(tmp_path: Path) -> None:
    """What ``tune`` writes keeps the section's ``area_map_file`` and ``flow_model_file``."""
    from pneumatic_arc.experiment import config as config_file

    motion = with_files(ROOT / 'config' / 'motion_arc.yaml', tmp_path / 'motion.yaml', 'motion_arc_node',
                        area_map_file=tmp_path / 'map.yaml', flow_model_file=tmp_path / 'flow.yaml')
    cfg = config_file.load(motion)
    out = tmp_path / 'written.yaml'
    config_file.write(out, cfg, 'motion_arc', 'test')
    again = config_file.load(out)
    assert again.model_file('motion_arc_node', 'area_map_file') == tmp_path / 'map.yaml'
    assert again.model_file('motion_arc_node', 'flow_model_file') == tmp_path / 'flow.yaml'
    assert again.motion_arc == cfg.motion_arc

"""A node started with a bad parameter says so in one sentence and exits 2 (never a traceback)."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from pneumatic_arc.experiment import session

ROOT = Path(__file__).resolve().parents[1]
SINE = ROOT / 'config' / 'scenarios' / 'sine_moving.yaml'
INSTALLED = (ROOT / 'install' / 'pneumatic_arc' / 'lib' / 'pneumatic_arc' / 'plant_node').exists()


BAD = [
    # (node, parameters, what the one sentence says): each node once per kind of bad value
    ('arc_node', ['k_p_per_s:=-5.0'], 'parameter k_p_per_s = -5.0 is refused: it must be within 0..10000'),
    ('arc_node', ['k_p_per_s:=5'], 'parameter k_p_per_s = 5 must be a float like the default 40.0 (write 5.0'),
    ('arc_node', ['eta_pa:=0.0'], 'eta_pa = 0 Pa is impossible: it must be > 0'),
    ('arc_node', ['cq_initial:=2.0 0.0 0.0'], 'need cq_lower <= cq_initial <= cq_upper'),
    ('arc_node', ['area_map_file:=/nonexistent.yaml'], 'area map /nonexistent.yaml does not exist'),
    ('pid_node', ['p:=-1.0'], 'parameter p = -1.0 is refused: it must be within 0..1000'),
    ('pid_node', ['use_estimate:=3'], 'parameter use_estimate = 3 must be a bool'),
    ('kalman_node', ['measurement_noise_pa:=0.0'], 'measurement_noise_pa = 0 Pa is impossible'),
    ('kalman_node', ['process_noise_pa_per_s2:=abc'], "process_noise_pa_per_s2 = 'abc' must be a float"),
    ('kalman_node', ['realtime_priority:=-3'], 'realtime_priority = -3 is impossible'),
    ('trajectory_node', ['preview_horizon_s:=0.001'], 'preview_horizon_s = 0.001 s is impossible'),
    ('open_loop_node', ['flow_model_file:=/nope.yaml'], 'flow model /nope.yaml does not exist'),
    ('open_loop_node', ['pressure_pull_per_s:=-1.0'], 'parameter pressure_pull_per_s = -1.0 is refused'),
    ('recorder_node', ['bag_path:=/tmp'], '/tmp exists already, not overwriting'),
    ('recorder_node', ['bag_path:='], '-p bag_path:= gives bag_path no value'),
    # the bridge: the settings that keep a rig safe get physical checks
    ('plant_node', ['safe_voltage_v:=42.0'], 'safe_voltage_v = 42.0 is refused: it must be within 0..10'),
    ('plant_node', ['safe_voltage_v:=4.0'], "safe_voltage_v = 4 V is not the valves' closed centre (5 V)"),
    ('plant_node', ['command_timeout_s:=-1.0'], 'command_timeout_s = -1.0 is refused: it must be within 0..1'),
    ('plant_node', ['command_timeout_s:=0.0'], 'command_timeout_s = 0 s is impossible: it must be > 0'),
    ('plant_node', ['command_timeout_s:=0.0005'], 'command_timeout_s = 0.0005 s must be at least one period'),
    ('plant_node', ['rig_silence_timeout_s:=0.0'], 'rig_silence_timeout_s = 0 s is impossible: it must be > 0'),
    ('plant_node', ['max_pressure_b_pa:=2000000.0'], 'max_pressure_b_pa = 2e+06 Pa is at or above what the pressure '
                                                     'sensor can read'),
    ('plant_node', ['overpressure_margin_pa:=900000.0'], 'overpressure_margin_pa = 900000 Pa must be below'),
    ('plant_node', ['max_pressure_a_pa:=2000000.0'], 'max_pressure_a_pa = 2e+06 Pa is at or above what the pressure '
                                                    'sensor can read'),
    ('plant_node', ['position_guard:=soft'], "position_guard must be 'scenario', 'stroke' or 'off', not 'soft'"),
    ('plant_node', ['position_guard:=stroke'], 'position_guard stroke keeps the carriage within 0.005 .. 0.495 m '),
    ('plant_node', ['mode:=fast'], "mode must be 'lockstep' or 'realtime', not 'fast'"),
    ('plant_node', ['backend:=can'], "backend must be 'sim' or 'udp', not 'can'"),
    ('plant_node', ['sensor_qos:=fast'], "sensor_qos must be 'reliable' or 'best_effort'"),
    ('open_loop_node', ['command_qos:=fast'], "command_qos must be 'reliable' or 'best_effort'"),
    ('open_loop_node', [f"scenario_file:={ROOT / 'config' / 'scenarios' / 'motion_points.yaml'}"],
     'motion type points is a position reference, which only a closed-loop controller of valve A follows'),
    ('plant_node', ['cpu_affinity:=x'], "cpu_affinity = 'x' is not a comma-separated list of CPU numbers"),
    ('plant_node', ['cpu_affinity:=1'], 'cpu_affinity = 1 must be a str like the default \'\' (a number or a boolean '
                                        'is read as one: quote it, cpu_affinity:="\'1\'")'),
    ('plant_node', ['backend:=udp', 'rig_address:=udp://nowhere'], 'is not a rig address of the form udp://HOST:PORT'),
    ('plant_node', ['backend:=udp', 'rig_address:=udp://127.0.0.1:9'], 'no answer from a rig target at udp://127.0.0.1:9'),
    *[(node, ['scenario_file:=/nonexistent.yaml'], '/nonexistent.yaml: no such scenario file')
      for node in ('arc_node', 'pid_node', 'kalman_node', 'trajectory_node', 'open_loop_node', 'recorder_node',
                   'plant_node')],
    ('composed_session', ['k_p_per_s:=-5.0'], 'error: arc_node: parameter k_p_per_s = -5.0'),
    # a name the node does not declare: refused with the nearest it does, not run on the default
    ('plant_node', ['max_pressure_b:=300000.0'], 'max_pressure_b (nearest: max_pressure_b_pa, max_pressure_a_pa) is '
                                                 'not a parameter of plant_node; correct the name or leave it out (or '
                                                 'start with -p ignore_undeclared_parameters:=true'),
    ('plant_node', ['safe_voltage:=4.0'], 'safe_voltage (nearest: safe_voltage_v, safe_voltage_off_centre)'),
    ('arc_node', ['k_p_per_sec:=5.0'],
     'k_p_per_sec (nearest: k_p_per_s, k_s1_pa_per_s) is not a parameter of arc_node'),
    ('kalman_node', ['kalman_node:measurement_noise:=500.0'], 'measurement_noise (nearest: measurement_noise_pa)'),
    ('kalman_node', ['area_map_file:=/x.yaml'], 'area_map_file (no declared name is near it) is not a parameter'),
    ('recorder_node', ['bag_path:=/nonexistent/bag', 'controler:=arc'], 'controler (nearest: controller'),
    ('plant_node', ['backend:=udp', 'rig_address:=udp://127.0.0.1:9', 'rig_adress:=udp://127.0.0.1:9'],
     'rig_adress (nearest: rig_address)'),  # refused before the bridge looks for the rig
    # a rig address that cannot be one: said from the node with the address and why
    ('plant_node', ['backend:=udp', 'rig_address:=udp://256.1.1.1:5800'],
     "rig_address 'udp://256.1.1.1:5800': 256.1.1.1 is not an IPv4 address"),
    ('plant_node', ['backend:=udp', 'rig_address:=udp://nonexistent.invalid:5800'],
     "rig_address 'udp://nonexistent.invalid:5800': the host name nonexistent.invalid does not resolve"),
    ('plant_node', ['backend:=udp', 'rig_address:=udp://[::1]:5800'],
     "rig_address 'udp://[::1]:5800': ::1 is an IPv6 address; the rig link is IPv4"),
]


@pytest.mark.skipif(not INSTALLED, reason='no colcon install/ (run make setup)')
@pytest.mark.parametrize(('node', 'params', 'says'), BAD)
def test_bad_start_parameter_is_one_sentence_and_exit_2(node: str, params: list[str], says: str) -> None:
    scenario = [] if any(p.startswith('scenario_file:=') for p in params) else [f'scenario_file:={SINE}']
    if node == 'recorder_node' and not any(p.startswith('bag_path:=') for p in params):
        scenario.append('bag_path:=/nonexistent/bag')  # required: its absence would be said first
    args = [arg for p in [*scenario, *params] for arg in ('-p', p)]
    done = subprocess.run([str(session.executable(node)), '--ros-args', *args], env=session.session_environment(),
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    assert 'Traceback' not in done.stderr
    said = done.stderr.strip().splitlines()
    assert len(said) == 1 and f'{node}: error: ' in said[0] and says in said[0], done.stderr
    assert said[0].count(f'{node}: ') == 1, said  # the node named once, not 'arc_node: error: arc_node: ...'


@pytest.mark.skipif(not INSTALLED, reason='no colcon install/ (run make setup)')
def test_a_session_that_ends_in_an_error_leaves_no_temporary_files(tmp_path: Path,
                                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    """The nodes' statistics files live in a temporary directory that goes with the session, also
    when a node refuses to start (none is left behind in /tmp)."""
    import tempfile

    from pneumatic_arc.experiment import scenario

    temporary = tmp_path / 'tmp'
    temporary.mkdir()
    monkeypatch.setattr(tempfile, 'tempdir', str(temporary))
    params = tmp_path / 'bad.yaml'
    params.write_text((ROOT / 'config' / 'arc.yaml').read_text().replace('k_p_per_s:', 'k_p_per_s: -5.0 #', 1))
    with pytest.raises(session.SessionError, match='refused to start'):
        session.run_session(scenario.load(SINE), 'arc', tmp_path / 'bag', params_file=params, quiet=True)
    assert list(temporary.iterdir()) == []


@pytest.mark.skipif(not INSTALLED, reason='no colcon install/ (run make setup)')
@pytest.mark.parametrize('node', ['arc_node', 'pid_node', 'kalman_node', 'trajectory_node', 'open_loop_node',
                                  'recorder_node', 'plant_node'])
def test_a_node_started_without_its_scenario_names_the_parameter(node: str, tmp_path: Path) -> None:
    args = ['-p', f'bag_path:={tmp_path / "bag"}'] if node == 'recorder_node' else []
    done = _started(node, [*args, '-p', f'scenario_flie:={SINE}'])
    said = done.stderr.strip().splitlines()
    assert done.returncode == 2 and len(said) == 1, done.stderr
    assert said[0].startswith(f'{node}: error: no scenario_file given (scenario_flie was given: is it scenario_file '
                              'misspelt?); start it with -p scenario_file:=FILE.yaml'), said
    assert not (tmp_path / 'bag').exists()


def _started(node: str, args: list[str]) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(session.executable(node)), '--ros-args', *args], env=session.session_environment(),
                          capture_output=True, text=True, timeout=60)


@pytest.mark.skipif(not INSTALLED, reason='no colcon install/ (run make setup)')
def test_an_existing_bag_is_refused_in_the_words_of_the_node_not_of_the_cli() -> None:
    done = _started('recorder_node', ['-p', f'scenario_file:={SINE}', '-p', 'bag_path:=/tmp'])
    assert done.returncode == 2
    assert 'bag_path /tmp exists already, not overwriting; give bag_path a directory that does not exist (the ' \
           'session launch file: bag:=DIR)' in done.stderr
    assert '--bag' not in done.stderr  # an option of `pneumatic-arc experiment`, which started nothing here


@pytest.mark.skipif(not INSTALLED, reason='no colcon install/ (run make setup)')
def test_a_parameter_file_with_a_misspelt_name_stops_the_node_and_other_sections_do_not(tmp_path: Path) -> None:
    params = tmp_path / 'params.yaml'
    params.write_text('arc_node:\n  ros__parameters:\n    k_p_per_sec: 20.0\n'
                      'kalman_node:\n  ros__parameters:\n    not_an_arc_parameter: 1.0\n')
    done = _started('arc_node', ['-p', f'scenario_file:={SINE}', '--params-file', str(params)])
    assert done.returncode == 2, done.stderr
    said = done.stderr.strip().splitlines()
    assert said == ['arc_node: error: k_p_per_sec (nearest: k_p_per_s, k_s1_pa_per_s) is not a parameter of '
                    'arc_node; correct the name or leave it out (or start with -p ignore_undeclared_parameters:=true '
                    'to run without it).'], said  # kalman_node's section is not arc_node's concern
    everyone = tmp_path / 'everyone.yaml'
    everyone.write_text('/**:\n  ros__parameters:\n    sensor_qos: reliable\n    sensor_qoss: reliable\n')
    done = _started('kalman_node', ['-p', f'scenario_file:={SINE}', '--params-file', str(everyone)])
    assert done.returncode == 2 and 'sensor_qoss (nearest: sensor_qos) is not a parameter of kalman_node' in \
        done.stderr, done.stderr


@pytest.mark.skipif(not INSTALLED, reason='no colcon install/ (run make setup)')
def test_composed_refuses_a_name_no_node_declares_before_it_creates_the_bag(tmp_path: Path) -> None:
    bag = tmp_path / 'bag'
    done = _started('composed_session', ['-p', f'scenario_file:={SINE}', '-p', f'bag_path:={bag}',
                                         '-p', 'k_p_per_sec:=5.0'])
    said = done.stderr.strip().splitlines()
    assert done.returncode == 2 and said == [
        'composed_session: error: k_p_per_sec (nearest: k_p_per_s, k_s1_pa_per_s) is a parameter of no node of '
        'composed_session; correct the name or leave it out (or start with -p ignore_undeclared_parameters:=true to '
        'run without it).'], done.stderr
    assert not bag.exists()  # refused before the recorder created its bag


def _cli(args: list[str]) -> subprocess.CompletedProcess[str]:
    import sys
    return subprocess.run([sys.executable, '-m', 'pneumatic_arc.cli', *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=300)


@pytest.mark.skipif(not INSTALLED, reason='no colcon install/ (run make setup)')
def test_experiment_checks_its_parameter_file_before_any_node_starts(tmp_path: Path) -> None:
    """``experiment --config`` with a misspelt gain ran ARC on the node's default, exit 0."""
    from graph_support import short_file

    sc = short_file(tmp_path, 1.2)
    for edit, says in (
            (('k_p_per_s:', 'k_p_per_sec:'), "arc_node: unknown parameter 'k_p_per_sec' for ArcParams (nearest: "
                                             'k_p_per_s, k_s1_pa_per_s)'),
            (('k_p_per_s:', 'k_p_per_s: -5.0 #'), 'k_p_per_s = -5 1/s is impossible'),
            (('arc_node:', 'plant_node:\n  ros__parameters:\n    mode: realtime\narc_node:'),
             "the section 'plant_node' reaches no node of a session")):
        params = tmp_path / 'params.yaml'
        params.write_text((ROOT / 'config' / 'arc.yaml').read_text().replace(*edit, 1))
        bag = tmp_path / 'bag'
        done = _cli(['experiment', str(sc), '--controller', 'arc', '--config', str(params), '--bag', str(bag),
                     '--quiet'])
        said = done.stderr.strip().splitlines()
        assert done.returncode == 2 and len(said) == 1 and says in said[0], done.stderr
        assert said[0].startswith(f'pneumatic-arc: error: {params}')
        assert not bag.exists()  # no node started: the recorder would have created it


@pytest.mark.skipif(not INSTALLED, reason='no colcon install/ (run make setup)')
def test_experiment_names_the_nearest_bridge_parameter_and_a_rig_address_that_cannot_be_one(tmp_path: Path) -> None:
    from graph_support import short_file

    sc = short_file(tmp_path, 1.2)
    bag = tmp_path / 'bag'
    cases = [
        (['--bridge-param', 'max_pressure_b=3e5'], "--bridge-param: 'max_pressure_b' is not a parameter of the bridge "
                                                    'a session may set (nearest: max_pressure_b_pa, '
                                                    'max_pressure_a_pa)'),
        (['--rig', 'udp://256.1.1.1:5800'], "--rig: 'udp://256.1.1.1:5800': 256.1.1.1 is not an IPv4 address (four "
                                            'numbers 0..255, as in 192.168.1.50).'),
        (['--rig', 'udp://nonexistent.invalid:5800'], "--rig: 'udp://nonexistent.invalid:5800': the host name "
                                                      'nonexistent.invalid does not resolve to an IPv4 address'),
        (['--rig', 'udp://[::1]:5800'], "--rig: 'udp://[::1]:5800': ::1 is an IPv6 address; the rig link is IPv4"),
    ]
    for extra, says in cases:
        done = _cli(['experiment', str(sc), '--controller', 'arc', '--bag', str(bag), '--quiet', *extra])
        said = done.stderr.strip().splitlines()
        assert done.returncode == 2 and len(said) == 1 and said[0].startswith(f'pneumatic-arc: error: {says}'), \
            (extra, done.stderr)
        assert not bag.exists()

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
    ('trajectory_node', ['flow_model_file:=/nope.yaml'], 'flow model /nope.yaml does not exist'),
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
    ('plant_node', ['mode:=fast'], "mode must be 'lockstep' or 'realtime', not 'fast'"),
    ('plant_node', ['backend:=can'], "backend must be 'sim' or 'udp', not 'can'"),
    ('plant_node', ['sensor_qos:=fast'], "sensor_qos must be 'reliable' or 'best_effort'"),
    ('trajectory_node', ['command_qos:=fast'], "command_qos must be 'reliable' or 'best_effort'"),
    ('plant_node', ['cpu_affinity:=x'], "cpu_affinity = 'x' is not a comma-separated list of CPU numbers"),
    ('plant_node', ['cpu_affinity:=1'], 'cpu_affinity = 1 must be a str like the default \'\' (a number or a boolean '
                                        'is read as one: quote it, cpu_affinity:="\'1\'")'),
    ('plant_node', ['backend:=udp', 'rig_address:=udp://nowhere'], 'is not a rig address of the form udp://HOST:PORT'),
    ('plant_node', ['backend:=udp', 'rig_address:=udp://127.0.0.1:9'], 'no answer from a rig target at udp://127.0.0.1:9'),
    *[(node, ['scenario_file:=/nonexistent.yaml'], '/nonexistent.yaml: no such scenario file')
      for node in ('arc_node', 'pid_node', 'kalman_node', 'trajectory_node', 'recorder_node', 'plant_node')],
    ('composed_session', ['k_p_per_s:=-5.0'], 'error: arc_node: parameter k_p_per_s = -5.0'),
]


@pytest.mark.skipif(not INSTALLED, reason='no colcon install/ (run make setup)')
@pytest.mark.parametrize(('node', 'params', 'says'), BAD)
def test_bad_start_parameter_is_one_sentence_and_exit_2(node: str, params: list[str], says: str) -> None:
    scenario = [] if any(p.startswith('scenario_file:=') for p in params) else [f'scenario_file:={SINE}']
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

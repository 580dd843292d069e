"""A node started with a bad parameter says so in one sentence and exits 2 (never a traceback)."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from pneumatic_arc.experiment import session

ROOT = Path(__file__).resolve().parents[1]
SINE = ROOT / 'config' / 'scenarios' / 'sine_moving.yaml'
INSTALLED = (ROOT / 'install' / 'pneumatic_arc' / 'lib' / 'pneumatic_arc' / 'plant_node').exists()


@pytest.mark.skipif(not INSTALLED, reason='no colcon install/ (run make setup)')
@pytest.mark.parametrize(('node', 'params', 'says'), [
    ('arc_node', ['k_p_per_s:=-5.0'], 'parameter k_p_per_s as given is refused: it must be within 0..'),
    ('arc_node', ['k_p_per_s:=5'], 'parameter k_p_per_s must be a float like the default'),
    ('plant_node', ['safe_voltage_v:=42.0'], "safe_voltage_v = 42.0 V is outside the valves' 0..10 V"),
    ('plant_node', ['command_timeout_s:=-1.0'], 'command_timeout_s = -1.0 must be at least one period'),
    ('plant_node', ['backend:=udp', 'rig_address:=udp://nowhere'], 'is not a rig address of the form udp://HOST:PORT'),
    ('plant_node', ['backend:=udp', 'rig_address:=udp://127.0.0.1:9'], 'no answer from a rig target at udp://127.0.0.1:9'),
])
def test_bad_start_parameter_is_one_sentence_and_exit_2(node: str, params: list[str], says: str) -> None:
    args = [arg for p in [f'scenario_file:={SINE}', *params] for arg in ('-p', p)]
    done = subprocess.run([str(session.executable(node)), '--ros-args', *args], env=session.session_environment(),
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    assert 'Traceback' not in done.stderr
    errors = [line for line in done.stderr.splitlines() if ': error: ' in line]
    assert len(errors) == 1 and says in errors[0], done.stderr

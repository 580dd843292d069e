"""The colcon install has the layout `ros2 run` uses, and the interface package imports."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest

import pneumatic_arc

ROOT = Path(__file__).resolve().parents[1]
INSTALL = ROOT / 'install'


@pytest.mark.skipif(not (INSTALL / 'setup.bash').exists(), reason='no colcon install/ (run make setup)')
def test_ros2_run_layout() -> None:
    share = INSTALL / 'pneumatic_arc' / 'share'
    assert (share / 'ament_index' / 'resource_index' / 'packages' / 'pneumatic_arc').exists()
    assert (share / 'pneumatic_arc' / 'package.xml').exists()
    assert (share / 'pneumatic_arc' / 'config' / 'arc.yaml').exists()
    assert (share / 'pneumatic_arc' / 'config' / 'pid.yaml').exists()
    assert (share / 'pneumatic_arc' / 'config' / 'scenarios' / 'step_moving.yaml').exists()
    for name in ('pneumatic-arc', 'plant_node', 'kalman_node', 'trajectory_node', 'open_loop_node', 'arc_node',
                 'pid_node', 'recorder_node', 'composed_session'):
        exe = INSTALL / 'pneumatic_arc' / 'lib' / 'pneumatic_arc' / name
        assert exe.exists() and os.access(exe, os.X_OK), name
    msgs = INSTALL / 'pneumatic_arc_msgs' / 'share' / 'pneumatic_arc_msgs' / 'msg'
    assert {p.name for p in msgs.glob('*.msg')} >= {'ArcState.msg', 'ValveCommand.msg', 'RigSample.msg',
                                                   'PressureEstimates.msg', 'ReferencePreview.msg'}


@pytest.mark.skipif(not (INSTALL / 'setup.bash').exists(), reason='no colcon install/ (run make setup)')
def test_installed_executable_and_messages_run_from_a_sourced_shell() -> None:
    script = (f'source {ROOT}/env.sh >/dev/null && cd /tmp && pneumatic-arc --version && '
              'python -c "from pneumatic_arc_msgs.msg import ArcState; print(ArcState.POINTS, ArcState().count)"')
    out = subprocess.run(['bash', '-c', script], capture_output=True, text=True, check=True)
    assert f'pneumatic_arc {pneumatic_arc.__version__}' in out.stdout  # the installed copy is this checkout's
    assert out.stdout.strip().endswith('10 0')


def test_latency_histogram_percentiles_match_numpy_within_a_bin() -> None:
    import numpy as np

    from pneumatic_arc.realtime import LatencyHistogram

    samples = np.random.default_rng(0).gamma(2.0, 0.0008, 20000)
    h = LatencyHistogram()
    for s in samples:
        h.add(float(s))
    for q in (50.0, 99.0):
        value = h.percentile_ms(q)
        assert value is not None
        assert abs(value - 1e3 * float(np.percentile(samples, q))) <= 0.011  # one 10 µs bin
    assert LatencyHistogram().percentile_ms(50.0) is None


@pytest.mark.skipif(not (INSTALL / 'setup.bash').exists(), reason='no colcon install/ (run make setup)')
def test_installed_tune_refuses_to_write_its_gains_into_the_install(tmp_path: Path) -> None:
    """From an install the default parameter file is the installed copy, which a rebuild replaces:
    tune says so in one sentence and exits 2 before searching; with --config it writes that file."""
    base = (f'source {ROOT}/env.sh >/dev/null && cd {tmp_path} && pneumatic-arc tune '
            f'{ROOT}/config/scenarios/step_moving.yaml --controller pid --budget 1 --sampler legacy')
    refused = subprocess.run(['bash', '-c', base], capture_output=True, text=True)
    assert refused.returncode == 2, refused.stderr
    assert 'installed copy' in refused.stderr and '--config FILE' in refused.stderr
    assert 'Traceback' not in refused.stderr and refused.stderr.count('\n') == 1
    own = tmp_path / 'pid.yaml'
    own.write_text((ROOT / 'config' / 'pid.yaml').read_text())
    wrote = subprocess.run(['bash', '-c', f'{base} --config {own}'], capture_output=True, text=True)
    assert wrote.returncode == 0, wrote.stderr
    assert f'wrote {own}' in wrote.stdout
    assert '--config' in own.read_text().splitlines()[2]  # the header names the command that wrote it
    # the same for the commands that write the valve map and the thermal model, before their tests run
    for command in ('identify-valve --points 5', 'identify-thermal'):
        script = f'source {ROOT}/env.sh >/dev/null && cd {tmp_path} && pneumatic-arc {command}'
        out = subprocess.run(['bash', '-c', script], capture_output=True, text=True)
        assert out.returncode == 2 and 'installed copy' in out.stderr and '--out FILE' in out.stderr, out.stderr

"""Closed-loop motion through the node graph: a lockstep session equals the in-process run, and the bag holds it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from graph_support import needs_install

from pneumatic_arc.bag import reader as bag_reader
from pneumatic_arc.cli.common import _bag_summary
from pneumatic_arc.experiment import config as config_file
from pneumatic_arc.experiment import runner, scenario, session

ROOT = Path(__file__).resolve().parents[1]


def short_motion(tmp_path: Path, name: str, seconds: float) -> scenario.Scenario:
    """A reference motion scenario cut to ``seconds``, as a file the nodes read."""
    text = (ROOT / 'config' / 'scenarios' / f'{name}.yaml').read_text()
    text = text.replace('duration: 10.0', f'duration: {seconds}').replace('duration: 8.0', f'duration: {seconds}')
    moves = [line for line in text.splitlines() if line.lstrip().startswith('- {target_m')]
    for line in moves[1:]:  # one short move that ends within the run
        text = text.replace(line + '\n', '')
    for line in moves[:1]:
        short = line.replace('target_m: 0.25', 'target_m: 0.10').replace('dwell_s: 1.0', 'dwell_s: 0.2')
        text = text.replace(line, short)
    path = tmp_path / f'{name}.yaml'
    path.write_text(text)
    return scenario.load(path)


@needs_install
@pytest.mark.parametrize(('motion', 'compose', 'name', 'seconds'), [
    ('motion_arc', True, 'motion_sine', 1.6), ('motion_pid', False, 'motion_sine', 1.6),
    ('motion_arc', True, 'motion_points', 1.6)])
def test_lockstep_motion_session_equals_the_in_process_run(tmp_path: Path, motion: str, compose: bool, name: str,
                                                           seconds: float) -> None:
    sc = short_motion(tmp_path, name, seconds)
    result = session.run_session(sc, 'arc', tmp_path / 'bag', compose=compose, quiet=True, motion=motion)
    recorded = bag_reader.read(result.bag)
    assert not recorded.partial
    cfg = config_file.load_session('arc', motion)
    reference = runner.run(sc, 'arc', config=cfg, motion=motion)
    for column in ('u_a_v', 'u_b_v', 'x_estimate_m', 'v_estimate_m_per_s', 'a_estimate_m_per_s2', 'p_a_estimate_pa',
                   'x_desired_m', 'x_error_m', 'motion_complete'):
        assert np.isfinite(recorded.data[column]).all(), column
        np.testing.assert_allclose(recorded.data[column], reference.data[column], rtol=1e-12, atol=1e-12,
                                   err_msg=column)
    assert recorded.custom_data['motion_controller'] == motion
    assert motion + '_node' in recorded.custom_data['parameters_1']
    # evaluate reads the position block from the bag as simulate computes it in process
    _, _, summary, _ = _bag_summary(result.bag, recorded)
    assert summary['motion_controller'] == motion
    position = summary['position']['true']
    expected = runner.run(sc, 'arc', config=cfg, motion=motion).data
    error = np.abs(expected['x_true_m'] - expected['x_desired_m'])[expected['time_s'] >= sc.metrics_start_s]
    assert position['max_abs_error_m'] == pytest.approx(float(np.max(error)), rel=1e-12)


def test_a_stiffness_reference_is_refused_by_a_session_before_any_node_starts(tmp_path: Path) -> None:
    import subprocess
    import sys

    bag = tmp_path / 'bag'
    done = subprocess.run([sys.executable, '-m', 'pneumatic_arc.cli', 'experiment',
                           str(ROOT / 'config' / 'scenarios' / 'motion_stiffness.yaml'), '--controller', 'arc',
                           '--motion', 'motion_arc', '--bag', str(bag)], capture_output=True, text=True, cwd=ROOT,
                          timeout=120)
    assert done.returncode == 2 and 'a stiffness reference is worked out from the estimates' in done.stderr
    assert 'Traceback' not in done.stderr and not bag.exists()


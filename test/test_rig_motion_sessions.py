"""A closed-loop motion session through the bridge against a rig target (``--rig udp://``, ``--motion
motion_arc``, lockstep): the Python reference target runs plant_sim, so the session equals the in-process
run bit for bit; the C target simulates a carriage of its own, which the motion loop must still track."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import strict
from graph_support import needs_install
from rig_targets import RigTarget

from pneumatic_arc.experiment import scenario

ROOT = Path(__file__).resolve().parents[1]
DURATION_S = 2.5
"""motion_sine cut short: at rest to 1 s, then the sine rising over its first second and on."""


@needs_install
@pytest.mark.slow
def test_a_motion_session_over_udp_equals_the_in_process_run_or_tracks_the_c_targets_carriage(
        tmp_path: Path, rig_target: RigTarget) -> None:
    from pneumatic_arc.bag import reader as bag_reader
    from pneumatic_arc.experiment import runner, session

    path = tmp_path / 'motion_short.yaml'
    path.write_text((ROOT / 'config' / 'scenarios' / 'motion_sine.yaml').read_text()
                    .replace('duration: 10.0', f'duration: {DURATION_S}'))
    sc = scenario.load(path)
    with rig_target.start(sc.path, mode='lockstep', stats=tmp_path / 'target.json') as (proc, (host, port)):
        result = session.run_session(sc, 'arc', tmp_path / 'bag', motion='motion_arc', compose=True, quiet=True,
                                     plant_overrides={'backend': 'udp', 'rig_address': f'udp://{host}:{port}'})
        assert proc.wait(timeout=10) == 0
    assert result.exit_status == 0
    target = strict.loads((tmp_path / 'target.json').read_text())
    assert target['periods'] == sc.steps and target['commands_applied'] == sc.steps
    recorded = bag_reader.read(result.bag).data
    x, x_d = recorded['x_measured_m'], recorded['x_desired_m']
    if rig_target.reference:  # the same simulator as the in-process run
        reference = runner.run(sc, 'arc', motion='motion_arc').data
        for key in ('x_measured_m', 'p_a_measured_pa', 'p_b_measured_pa', 'u_a_v', 'u_b_v', 'x_desired_m'):
            np.testing.assert_array_equal(recorded[key], reference[key], err_msg=key)
    else:
        # a rig of its own: its carriage starts where its simulator left it, not at the scenario's start; the
        # motion loop brings it to x_d while at rest and then tracks the sine
        moving = recorded['time_s'] >= 1.0
        error_m = np.abs(x - x_d)[moving]
        print(f'C target: the carriage from {x[0]:.4f} m; |x - x_d| from 1 s: max {error_m.max() * 1e3:.2f} mm, '
              f'mean {error_m.mean() * 1e3:.2f} mm')
        assert np.all(np.isfinite(x)) and error_m.max() < 2e-3
    assert result.stats['end_position_periods'] == 0 and result.stats['overpressure_periods_a'] == 0

"""Closed-loop motion through the node graph: a lockstep session equals the in-process run, and the bag holds it."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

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
    # replay reruns valve A's chain too (both filters, the motion law) and gives the recorded commands again
    from pneumatic_arc.experiment import replay

    again = replay.replay(recorded)
    for column in replay.COMPARED_A:
        np.testing.assert_array_equal(again.data[column], recorded.data[column], err_msg=column)


@needs_install
@pytest.mark.parametrize('compose', [False, True])
def test_a_motion_parameter_set_during_a_session_is_in_the_bag_and_replay_applies_it_at_its_time(
        tmp_path: Path, compose: bool) -> None:
    """What ``ros2 param set`` does mid-session to valve A's controller (a gain of the motion ARC) and to
    the carriage's filter (its jerk noise), through the nodes' parameter services from a node beside
    the session: both are in the bag at the period their node first answered with them, and replay
    applies them there, giving valve A's chain (both filters, the motion law) as recorded, to 0
    difference; without them it does not."""
    from graph_support import live_setter, session_heard

    from pneumatic_arc.experiment import replay
    from pneumatic_arc.experiment.live_changes import live_changes

    sc = short_motion(tmp_path, 'motion_sine', 1.6)
    cfg = config_file.load_session('arc', 'motion_arc')
    gain = cfg.controller('motion_arc').sliding_gain_n_s_per_m
    requests = [(500, '/motion_arc_node', 'sliding_gain_n_s_per_m', 3.0 * gain),
                (1100, '/kalman_node', 'jerk_noise_m_per_s3', 400.0)]
    futures: list[Any] = []

    listen = live_setter(requests, 'valve_a/command', futures)

    result = session_heard(
        lambda domain: session.run_session(sc, 'arc', tmp_path / 'bag', compose=compose, quiet=True, domain_id=domain,
                                           motion='motion_arc', plant_overrides={'expected_subscribers': '3'}),
        'test_live_motion_parameters', listen, more=lambda: not all(f.done() for f in futures), linger_s=5.0)
    assert isinstance(result, session.SessionResult)
    assert len(futures) == 2 and all(f.done() and f.result().results[0].successful for f in futures)
    rec = bag_reader.read(result.bag)
    changes = live_changes(rec.custom_data, rec.parameter_updates)
    assert [(c.node, c.name, c.old, c.new) for c in changes] == [
        ('/motion_arc_node', 'sliding_gain_n_s_per_m', gain, 3.0 * gain),
        ('/kalman_node', 'jerk_noise_m_per_s3', cfg.kalman.jerk_noise_m_per_s3, 400.0)]
    assert 0.5 <= changes[0].time_s < changes[1].time_s < sc.duration_s
    replayed = replay.replay(rec)
    assert replayed.applied == changes and replayed.not_applied == []
    for column in replay.COMPARED_A:
        assert replayed.max_abs_difference[column] == 0.0, (column, replayed.max_abs_difference)
    unchanged = replay.replay(dataclasses.replace(rec, parameter_updates=[]))
    assert unchanged.max_abs_difference['u_a_v'] > 1e-3
    # from the period the gain arrived in, not one earlier
    k = round(changes[0].time_s / sc.period_s)
    recorded, shifted = rec.data['u_a_v'], unchanged.data['u_a_v']
    assert recorded[k - 1] == shifted[k - 1] and recorded[k] != shifted[k]
    # --set-motion: valve A's controller replayed with the value for the whole replay, its live change held off
    held = replay.replay(rec, motion_overrides={'sliding_gain_n_s_per_m': gain})
    assert [(c, why) for c, why in held.not_applied] == [
        (changes[0], '--set-motion holds sliding_gain_n_s_per_m for the whole replay')]
    tripled = replay.replay(dataclasses.replace(rec, parameter_updates=[]),
                            motion_overrides={'sliding_gain_n_s_per_m': 3.0 * gain})
    assert not np.array_equal(tripled.data['u_a_v'][:k], held.data['u_a_v'][:k])
    assert np.array_equal(held.data['u_a_v'][:k], shifted[:k])
    with pytest.raises(replay.ReplayError, match=r"--set sliding_gain_n_s_per_m: not a parameter of kalman_node or "
                                                 r"arc_node .* give it with --set-motion sliding_gain_n_s_per_m="):
        replay.replay(rec, {'sliding_gain_n_s_per_m': gain})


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



@needs_install
def test_motion_pid_node_takes_a_valid_gain_live_and_refuses_an_invalid_one(tmp_path: Path) -> None:
    """motion_pid_node's set-parameters callback: a negative gain is refused with a reason naming it, a valid one is
    taken from the next period on, and each command is the core law's for the same inputs (estimates, preview)."""
    import time
    from types import SimpleNamespace

    import rclpy
    from builtin_interfaces.msg import Duration
    from graph_support import call_service, node_and_client
    from pneumatic_arc_msgs.msg import PressureEstimates, ReferencePreview, ValveCommand
    from rcl_interfaces.msg import Parameter as ParameterMsg
    from rcl_interfaces.msg import ParameterType, ParameterValue, SetParametersResult
    from rcl_interfaces.srv import SetParameters

    from pneumatic_arc.control import motion_pid
    from pneumatic_arc.control import period_inputs as pi
    from pneumatic_arc.experiment.motion import make_motion
    from pneumatic_arc.nodes.inputs import estimates_into
    from pneumatic_arc.nodes.messages import stamp
    from pneumatic_arc.nodes.qos import COMMAND_QOS, PREVIEW_QOS, SENSOR_QOS

    sc = short_motion(tmp_path, 'motion_sine', 1.6)
    readings = SimpleNamespace(measured_pressure_a_pa=3.0e5, measured_pressure_b_pa=3.0e5, position_m=0.1502,
                               velocity_m_per_s=0.0, chamber_b_pressure_pa=3.0e5, chamber_b_rate_pa_per_s=0.0,
                               supply_pressure_pa=5.5e5, chamber_a_pressure_pa=3.01e5, chamber_a_rate_pa_per_s=10.0,
                               position_estimate_m=0.1502, velocity_estimate_m_per_s=0.001,
                               acceleration_estimate_m_per_s2=0.0)
    with node_and_client('motion_pid_node', ['-p', f'scenario_file:={sc.path}'], 'test_client') as (_, node):
        commands: dict[int, float] = {}

        def on_command(m: ValveCommand) -> None:
            commands[m.header.stamp.nanosec // 1_000_000] = m.voltage_v

        node.create_subscription(ValveCommand, 'valve_a/command', on_command, COMMAND_QOS)
        pubs = {t: node.create_publisher(m, t, PREVIEW_QOS if t == 'reference/preview' else SENSOR_QOS)
                for t, m in (('estimator/pressures', PressureEstimates), ('reference/preview', ReferencePreview))}
        client = node.create_client(SetParameters, '/motion_pid_node/set_parameters')
        assert client.wait_for_service(timeout_sec=20.0)
        deadline = time.monotonic() + 20.0
        while any(p.get_subscription_count() == 0 for p in pubs.values()) and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
        preview = ReferencePreview(sample_period=Duration(sec=0, nanosec=1_000_000))
        preview.header.stamp = stamp(0)
        preview.pressure_pa, preview.rate_pa_per_s = [3e5] * 100, [0.0] * 100
        preview.position_m, preview.velocity_m_per_s = [0.15] * 100, [0.002] * 100
        preview.acceleration_m_per_s2, preview.jerk_m_per_s3 = [0.0] * 100, [0.0] * 100
        pubs['reference/preview'].publish(preview)

        def send(k: int) -> float:
            estimates = PressureEstimates(position_m=readings.position_m, velocity_m_per_s=0.0,
                                          measured_pressure_a_pa=3.0e5, measured_pressure_b_pa=3.0e5,
                                          position_estimate_m=readings.position_estimate_m,
                                          velocity_estimate_m_per_s=readings.velocity_estimate_m_per_s,
                                          acceleration_estimate_m_per_s2=0.0)
            estimates.chamber_b.pressure_pa, estimates.supply.pressure_pa = 3.0e5, 5.5e5
            estimates.chamber_a.pressure_pa, estimates.chamber_a.rate_pa_per_s = 3.01e5, 10.0
            estimates.header.stamp = stamp(k * 1_000_000)
            pubs['estimator/pressures'].publish(estimates)
            end = time.monotonic() + 10.0
            while k not in commands and time.monotonic() < end:
                rclpy.spin_once(node, timeout_sec=0.05)
            return commands[k]

        def set_gain(value: float) -> SetParametersResult:
            request = SetParameters.Request(parameters=[ParameterMsg(name='p_v_per_mm', value=ParameterValue(
                type=ParameterType.PARAMETER_DOUBLE, double_value=value))])
            return call_service(node, client, request).results[0]

        first = send(0)
        refused = set_gain(-1.0)
        assert not refused.successful and 'p_v_per_mm' in refused.reason
        assert set_gain(2.0).successful
        second = send(1)
    # the same two periods through the core (the node was started without a parameter file: the defaults)
    law = motion_pid.MotionPidController(motion_pid.MotionPidParams(), sc.period_s, make_motion(sc).limits_m)
    inputs = pi.empty()
    estimates_into(inputs, readings)
    inputs[pi.X_D:pi.MOTION_ACTIVE + 1] = 0.15, 0.002, 0.0, 0.0, np.nan, 1.0
    expected_first = float(law.step(inputs.copy())[0])
    law.set_params(motion_pid.MotionPidParams(p_v_per_mm=2.0))
    expected_second = float(law.step(inputs.copy())[0])
    assert first == pytest.approx(expected_first, abs=1e-12)
    assert second == pytest.approx(expected_second, abs=1e-12)
    assert second != pytest.approx(first, abs=1e-6)

"""Stale commands of valve A, real time: valve A's controller stalls while valve B's keeps answering, and the
bridge puts both valves in the safe state within its watchdog, as it does when valve B's falls silent."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
import strict
from graph_support import needs_install, node_and_client, short_file

from pneumatic_arc.experiment import scenario
from pneumatic_arc.rig.bridge.params import BridgeParams

CHARGE_A_V, CHARGE_B_V = 7.0, 6.0
"""Both valves charging their chambers (5 V is the closed centre)."""
STALL_AT = 150
"""Valve A's controller answers the samples before this one, then stalls (chamber A still far below supply)."""


@needs_install
@pytest.mark.serial
def test_valve_a_stalled_while_valve_b_answers_puts_both_valves_safe_within_the_watchdog(tmp_path: Path) -> None:
    import rclpy
    from pneumatic_arc_msgs.msg import RigSample, RigTruth, ValveCommand

    from pneumatic_arc.nodes.qos import BEST_EFFORT_SENSOR_QOS, COMMAND_QOS

    path = short_file(tmp_path, 2.0)
    path.write_text(path.read_text().replace('travel_m: 0.1', 'travel_m: 0.0'))
    sc = scenario.load(path)
    stats = tmp_path / 'stats.json'
    args = ['-p', f'scenario_file:={path}', '-p', 'mode:=realtime', '-p', 'sensor_qos:=best_effort',
            '-p', f'stats_file:={stats}', '-p', 'expected_subscribers:=1']
    timeout_periods = round(BridgeParams().command_timeout_s / sc.period_s)
    with node_and_client('plant_node', args, 'test_controllers') as (proc, node):
        pub_a = node.create_publisher(ValveCommand, 'valve_a/command', COMMAND_QOS)
        pub_b = node.create_publisher(ValveCommand, 'valve_b/command', COMMAND_QOS)
        state = {'last_a': -1, 'stalled': False}
        samples: dict[int, tuple[int, float, float]] = {}
        truth: dict[int, tuple[float, float]] = {}

        def on_sample(msg: RigSample) -> None:
            k = msg.header.stamp.sec * 1000 + msg.header.stamp.nanosec // 1_000_000
            samples[k] = (msg.status, msg.valve_a_applied_v, msg.valve_b_applied_v)
            pub_b.publish(ValveCommand(header=msg.header, voltage_v=CHARGE_B_V))  # valve B's controller answers on
            state['stalled'] = state['stalled'] or k >= STALL_AT
            if not state['stalled']:
                pub_a.publish(ValveCommand(header=msg.header, voltage_v=CHARGE_A_V))
                state['last_a'] = k

        def on_truth(msg: RigTruth) -> None:
            first = msg.header.stamp.sec * 1000 + msg.header.stamp.nanosec // 1_000_000
            for i in range(msg.count):
                truth[first + i * msg.period_ns // 1_000_000] = (msg.pressure_a_pa[i], msg.pressure_b_pa[i])

        node.create_subscription(RigSample, 'rig/sample', on_sample, BEST_EFFORT_SENSOR_QOS)
        node.create_subscription(RigTruth, 'rig/truth', on_truth, BEST_EFFORT_SENSOR_QOS)
        end = time.monotonic() + 60.0
        # valve A's controller stalls at STALL_AT; valve B's keeps answering every sample
        while proc.poll() is None and time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.05)
        assert proc.poll() == 0
    last = state['last_a']
    heard = sorted(k for k in samples if k > last)
    safe = [k for k in heard if samples[k][0] & RigSample.STATUS_SAFE_STATE]
    # the safe state from command_timeout_s after valve A's last command on (a few periods more: the command's
    # latency and the sample that notices), and to the end of the run, though valve B's commands kept coming
    # (the samples this test heard: a Python client does not hear every one of 1000 a second)
    assert safe and safe[0] - last >= timeout_periods - 2, (safe[:3], last)
    assert all(k in safe for k in heard if k - last > timeout_periods + 8)
    result = strict.loads(stats.read_text())
    remaining = sc.steps - (last + timeout_periods)
    assert remaining - 10 <= result['safe_state_periods'] <= remaining + 5, (result['safe_state_periods'], remaining)
    # both valves were held at the safe voltage, valve B's fresh commands included
    centre = BridgeParams().safe_voltage_v
    applied = np.array([samples[k][1:] for k in safe if k - last > timeout_periods + 8])
    assert len(applied) > 0 and np.all(applied == centre), applied[:5]
    # the effect on both chambers' true pressures: charging before, no longer charging after
    k = np.array(sorted(truth))
    pressures = np.array([truth[i] for i in k])

    def rate(first: int, periods: int) -> np.ndarray:
        at = [np.interp([first, first + periods], k, pressures[:, c]) for c in (0, 1)]
        return np.array([(b - a) / (periods * sc.period_s) for a, b in at])
    before, after = rate(last + timeout_periods - 30, 30), rate(last + timeout_periods + 25, 200)
    print(f'valve A stalled: safe state heard {safe[0] - last} periods after its last command; chambers A / B charged '
          f'at {before[0] / 1e3:.0f} / {before[1] / 1e3:.0f} kPa/s before, {after[0] / 1e3:.1f} / {after[1] / 1e3:.1f} '
          f'kPa/s after; {result["safe_state_periods"]} safe periods')
    assert np.all(before > 1e5), before
    assert np.all(after < 0.02 * before), (after, before)  # no longer charging (the gas cooling may lower it)

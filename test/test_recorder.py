"""The recorder node alone: what reaches its subscriptions reaches the bag, whichever way it is read."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
from graph_support import needs_install, node_and_client, short_file

from pneumatic_arc.bag import reader as bag_reader
from pneumatic_arc.experiment import domains


@needs_install
@pytest.mark.slow
def test_streams_without_a_valve_b_command_still_reach_the_bag(tmp_path: Path) -> None:
    """The recorder takes the per-period streams when valve B's command comes (module docstring of
    recorder_node); samples with no command at all (a controller that never answered) are taken by
    its timer and at close: every one of them is in the bag, and no command is."""
    import rclpy
    from pneumatic_arc_msgs.msg import RigSample

    from pneumatic_arc.nodes.messages import stamp
    from pneumatic_arc.nodes.qos import SENSOR_QOS

    path = short_file(tmp_path, 1.2)
    bag = tmp_path / 'bag'
    args = ['-p', f'scenario_file:={path}', '-p', f'bag_path:={bag}', '-p', 'controller:=arc']
    with node_and_client('recorder_node', args, 'test_recorder') as (proc, node):
        pub = node.create_publisher(RigSample, 'rig/sample', SENSOR_QOS)
        end = time.monotonic() + 20.0
        while pub.get_subscription_count() == 0 and time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.05)
        assert pub.get_subscription_count() == 1
        for k in range(300):
            msg = RigSample(pressure_b_pa=3e5 + k, pressure_a_pa=2e5, supply_pressure_pa=6e5)
            msg.header.stamp = stamp(k * 1_000_000)
            pub.publish(msg)
            time.sleep(0.001)
        time.sleep(0.5)
        proc.terminate()
        assert proc.wait(timeout=20) == 0
    recorded = bag_reader.read(bag)
    p_b = recorded.data['p_b_measured_pa']
    assert np.array_equal(p_b[:300], 3e5 + np.arange(300.0))
    assert np.all(np.isnan(recorded.data['u_b_v']))


@pytest.mark.parametrize(('controller', 'absent', 'present'), [('arc', '/pid/state', '/arc/state'),
                                                              ('pid', '/arc/state', '/pid/state')])
def test_the_recorder_subscribes_to_the_running_controllers_state_only(
        controller: str, absent: str, present: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A subscriber of the other controller's state has no publisher in a session (``ros2 doctor`` flags it)."""
    import os

    import rclpy

    from pneumatic_arc.nodes.recorder_node import RecorderNode

    monkeypatch.setitem(os.environ, 'ROS_DOMAIN_ID', str(domains.scratch()))
    monkeypatch.setitem(os.environ, 'ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    rclpy.init(args=['--ros-args', '-p', f'scenario_file:={short_file(tmp_path, 1.2)}',
                     '-p', f'bag_path:={tmp_path / "bag"}', '-p', f'controller:={controller}'])
    try:
        recorder = RecorderNode()
        end = time.monotonic() + 10.0
        while recorder.count_subscribers(present) == 0 and time.monotonic() < end:
            time.sleep(0.05)  # the graph lists the node's own subscriptions once the middleware has them
        assert recorder.count_subscribers(present) == 1
        assert recorder.count_subscribers(absent) == 0
        assert absent not in recorder.expected and not (tmp_path / 'bag').exists()  # built, not started: no bag
        recorder.destroy_node()
    finally:
        rclpy.shutdown()

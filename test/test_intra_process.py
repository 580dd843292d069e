"""Intra-process delivery (nodes/intra_process.py) against the middleware it stands in for.

In one process: what a wired publisher hands over is what the middleware would have delivered
(the same CDR bytes, the same messages, in the order of publication, to callback and taken
subscriptions alike), and nothing reaches the process's subscriptions twice; once a subscriber
outside the process is matched, the topic goes through the middleware, every message exactly
once to every subscriber. Through the graph: a composed session that someone outside listens to
equals the in-process run, and the listener hears every command.
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from graph_support import needs_install, session_heard

from pneumatic_arc.bag import reader as bag_reader
from pneumatic_arc.experiment import domains, runner, scenario, session


def _append_data(into: list[int]) -> Callable[[Any], None]:
    return lambda msg: into.append(msg.data)


def _spin_for(executor: object, seconds: float) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.02)  # type: ignore[attr-defined]


def test_a_wired_topic_is_handed_over_once_and_goes_outside_when_listened_to(monkeypatch: pytest.MonkeyPatch) -> None:
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.qos import QoSProfile
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Int32

    from pneumatic_arc.nodes import intra_process
    from pneumatic_arc.nodes.inputs import give_back, take_raw, taken_subscription
    from pneumatic_arc.nodes.intra_process import IntraProcess

    monkeypatch.setitem(os.environ, 'ROS_DOMAIN_ID', str(domains.scratch()))
    monkeypatch.setitem(os.environ, 'ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    monkeypatch.setattr(intra_process, 'CHECK_S', 0.0)  # look for outside subscribers at every publication
    rclpy.init()
    try:
        talker, listener = rclpy.create_node('test_talker'), rclpy.create_node('test_listener')
        raw: list[bytes] = []
        objects: list[int] = []
        listener.create_subscription(Int32, 'valve_b/command', raw.append, 10, raw=True)
        listener.create_subscription(Int32, 'valve_b/command', _append_data(objects), 10)
        taken = taken_subscription(listener, Int32, 'valve_b/command', QoSProfile(depth=10))
        unwired: list[int] = []
        listener.create_subscription(Int32, 'numbers', _append_data(unwired), 10)  # not per period
        pub = talker.create_publisher(Int32, 'valve_b/command', 10)
        other = talker.create_publisher(Int32, 'numbers', 10)
        executor = EventsExecutor()
        executor.add_node(talker)
        executor.add_node(listener)
        end = time.monotonic() + 10.0
        while (pub.get_subscription_count() < 3 or other.get_subscription_count() < 1) and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        intra = IntraProcess.wire([talker, listener])
        assert intra.report()['topics'] == {'/valve_b/command': 'in process'}

        for i in range(5):
            pub.publish(Int32(data=i))  # a message object
        pub.publish(serialize_message(Int32(data=5)))  # and CDR bytes, as the nodes publish
        other.publish(Int32(data=7))
        assert raw == [] and objects == []  # queued, not called from within publish
        intra.drain(0)
        expected = [serialize_message(Int32(data=i)) for i in range(6)]
        assert raw == expected and objects == list(range(6))
        assert list(take_raw(taken)) == expected
        _spin_for(executor, 0.5)
        assert raw == expected and objects == list(range(6))  # the middleware delivered none of them again
        assert unwired == [7]  # an unwired topic went through the middleware as ever
        assert list(take_raw(taken)) == []
        assert intra.delivered == 18

        # a subscriber the process did not wire (as one outside it would be): the topic leaves the process
        heard: list[int] = []
        outsider = rclpy.create_node('test_outsider')
        outsider.create_subscription(Int32, 'valve_b/command', _append_data(heard), 10)
        executor.add_node(outsider)
        end = time.monotonic() + 10.0
        while pub.get_subscription_count() < 4 and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        for i in range(10, 15):
            pub.publish(Int32(data=i))
        assert not intra.pending and intra.report()['topics'] == {'/valve_b/command': 'middleware'}
        end = time.monotonic() + 10.0
        while (len(heard) < 5 or len(objects) < 11) and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        _spin_for(executor, 0.3)
        assert heard == list(range(10, 15))
        assert objects == [*range(6), *range(10, 15)] and len(raw) == 11  # each exactly once
        assert [int.from_bytes(d[4:8], 'little') for d in take_raw(taken)] == list(range(10, 15))

        # a publication from another thread goes through the middleware: a queued callback would wait
        # for the spin loop, and nothing would wake it
        executor.remove_node(outsider)
        outsider.destroy_node()
        end = time.monotonic() + 10.0
        while pub.get_subscription_count() > 3 and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        intra2 = IntraProcess.wire([talker, listener])
        worker = threading.Thread(target=lambda: pub.publish(Int32(data=20)))
        worker.start()
        worker.join()
        assert not intra2.pending
        end = time.monotonic() + 10.0
        while objects[-1] != 20 and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        assert objects[-1] == 20
        give_back(listener, [taken])
        executor.shutdown()
        for node in (talker, listener):
            node.destroy_node()
    finally:
        rclpy.shutdown()


@needs_install
def test_a_composed_session_listened_to_from_outside_equals_the_in_process_run(
        short_scenario: scenario.Scenario, tmp_path: Path) -> None:
    """valve_b/command goes through the middleware once this process subscribes to it, the other
    per-period topics stay in the composed process; the result is the in-process run's, and every
    command reaches the outside listener."""
    from pneumatic_arc_msgs.msg import ValveCommand

    from pneumatic_arc.nodes.qos import COMMAND_IN_QOS

    heard: set[int] = set()
    result = session_heard(
        lambda domain: session.run_session(short_scenario, 'arc', tmp_path / 'bag', compose=True, quiet=True,
                                           domain_id=domain, plant_overrides={'expected_subscribers': '3'}),
        'test_listener', lambda node: node.create_subscription(
            ValveCommand, 'valve_b/command', lambda m: heard.add(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec),
            COMMAND_IN_QOS),
        more=lambda: len(heard) < short_scenario.steps, linger_s=2.0)
    assert isinstance(result, session.SessionResult)
    topics = result.stats['intra_process']['topics']
    print(f'intra-process: {topics}, {result.stats["intra_process"]["delivered"]} handed over, '
          f'{len(heard)} commands heard outside')
    assert topics['/valve_b/command'] == 'middleware' and topics['/rig/sample'] == 'middleware'
    assert topics['/estimator/pressures'] == 'in process' and topics['/valve_a/command'] == 'in process'
    assert len(heard) == short_scenario.steps
    recorded = bag_reader.read(result.bag)
    assert recorded.custom_data['intra_process'] == 'true'
    reference = runner.run(short_scenario, 'arc')
    np.testing.assert_allclose(recorded.data['u_b_v'], reference.data['u_b_v'], rtol=0, atol=1e-9)
    np.testing.assert_allclose(recorded.data['u_a_v'], reference.data['u_a_v'], rtol=0, atol=1e-9)

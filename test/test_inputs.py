"""The nodes' helpers against rclpy itself: a taken subscription and the EventsExecutor (it never
calls it back, and what it received is there to take: nodes/inputs.py relies on both), the loop
logger's lines on /rosout (nodes/loop_log.py) and the deferred /diagnostics (nodes/diagnostics.py)."""

from __future__ import annotations

import itertools
import time


def test_the_events_executor_never_calls_a_taken_subscription_back(ros_domain: None) -> None:
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.qos import QoSProfile
    from std_msgs.msg import Int32

    from pneumatic_arc.nodes.inputs import give_back, take_raw, taken_subscription

    node = rclpy.create_node('test_taken')
    called: list[bytes] = []
    taken = taken_subscription(node, Int32, 'numbers', QoSProfile(depth=10))
    node.create_subscription(Int32, 'numbers', called.append, 10, raw=True)  # the same topic, called back
    executor = EventsExecutor()
    executor.add_node(node)
    pub = node.create_publisher(Int32, 'numbers', 10)
    end = time.monotonic() + 10.0
    while pub.get_subscription_count() < 2 and time.monotonic() < end:
        executor.spin_once(timeout_sec=0.05)
    for i in range(5):
        pub.publish(Int32(data=i))
    node.create_timer(0.01, lambda: None)  # a new entity: the executor looks at the node again
    end = time.monotonic() + 10.0
    while len(called) < 5 and time.monotonic() < end:
        executor.spin_once(timeout_sec=0.05)
    assert len(called) == 5  # the executor ran: the plain subscription got every message
    received = [int.from_bytes(data[4:8], 'little') for data in take_raw(taken)]
    assert received == [0, 1, 2, 3, 4]  # and the taken one holds them all, never called back
    assert taken not in list(node.subscriptions)
    give_back(node, [taken])
    assert taken in list(node.subscriptions)
    executor.shutdown()
    node.destroy_node()


def test_the_loop_logger_reaches_rosout_as_the_nodes_own_lines_do(ros_domain: None) -> None:
    """LoopLogger calls rcutils directly (nodes/loop_log.py): its lines must arrive on /rosout with the
    node's name and the level asked, like a line of ``get_logger()``, and respect the logger's level."""
    import rclpy
    from rcl_interfaces.msg import Log
    from rclpy.logging import LoggingSeverity
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    from pneumatic_arc.nodes.loop_log import LoopLogger

    node = rclpy.create_node('test_loop_logger')
    listener = rclpy.create_node('test_rosout_listener')
    lines: list[Log] = []
    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    listener.create_subscription(Log, '/rosout', lines.append, qos)
    log = LoopLogger(node, 'test_function')
    node.get_logger().set_level(LoggingSeverity.WARN)
    log('info', 'below the level: not logged')
    node.get_logger().set_level(LoggingSeverity.INFO)
    log('info', 'step 1000/10000 (10%)')
    log('error', 'chamber B above its limit')
    node.get_logger().info('the same through rclpy')
    end = time.monotonic() + 10.0
    while len([m for m in lines if m.name == 'test_loop_logger']) < 3 and time.monotonic() < end:
        rclpy.spin_once(listener, timeout_sec=0.05)
    mine = [(m.level, m.msg, m.function) for m in lines if m.name == 'test_loop_logger']
    here = 'test_the_loop_logger_reaches_rosout_as_the_nodes_own_lines_do'
    assert mine == [(Log.INFO, 'step 1000/10000 (10%)', 'test_function'),
                    (Log.ERROR, 'chamber B above its limit', 'test_function'),
                    (Log.INFO, 'the same through rclpy', here)]
    listener.destroy_node()
    node.destroy_node()


def test_deferred_diagnostics_wait_for_the_answer_but_not_forever(ros_domain: None) -> None:
    """Diagnostics(deferred=True), nodes/diagnostics.py: while the node answers, each status goes out at the
    first answer after its timer marked it due (publish_if_due), never from the timer; nothing goes
    out before it is due; and a node that stops answering still reports, from its timer."""
    import rclpy

    from pneumatic_arc.nodes.diagnostics import Diagnostics

    node = rclpy.create_node('test_deferred_diagnostics')
    reported: list[float] = []
    period = 0.3

    def report() -> tuple[int, str, dict[str, str]]:
        reported.append(time.monotonic())
        return 0, 'ok', {}

    diagnostics = Diagnostics(node, report, period_s=period, deferred=True)
    started = time.monotonic()
    diagnostics.publish_if_due()
    assert reported == []  # not due yet: an answer alone sends nothing
    # answering every 10 ms: each status goes out at the first answer after it fell due
    answered: list[float] = []
    while time.monotonic() - started < 4 * period:
        rclpy.spin_once(node, timeout_sec=0.01)
        before = len(reported)
        diagnostics.publish_if_due()
        if len(reported) > before:
            answered.append(time.monotonic())
    assert len(answered) == len(reported) >= 3  # every one sent at an answer, none by the timer
    assert all(b - a > 0.5 * period for a, b in itertools.pairwise(reported))
    # no answers: the timer sends each status itself
    count = len(reported)
    end = time.monotonic() + 4 * period
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.01)
    assert len(reported) - count >= 3
    node.destroy_node()

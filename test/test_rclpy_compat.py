"""Each private rclpy API the nodes rely on (nodes/rclpy_compat.py), against the installed rclpy."""

from __future__ import annotations

import pytest


def test_parameter_overrides_hold_what_the_command_line_gave_declared_or_not(ros_domain: None) -> None:
    import rclpy
    from rclpy.context import Context

    from pneumatic_arc.nodes.rclpy_compat import parameter_overrides

    context = Context()
    rclpy.init(args=['x', '--ros-args', '-p', 'gain_per_s:=3.5', '-p', 'never_declared:=true'], context=context)
    try:
        node = rclpy.create_node('test_overrides', context=context)
        overrides = parameter_overrides(node)
        assert overrides['gain_per_s'].value == 3.5
        assert overrides['never_declared'].value is True
        node.declare_parameter('gain_per_s', 1.0)
        assert node.get_parameter('gain_per_s').value == 3.5  # the same values the declaration takes
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)


def test_rcl_error_is_what_init_raises_for_arguments_rcl_refuses() -> None:
    import rclpy
    from rclpy.context import Context

    from pneumatic_arc.nodes.rclpy_compat import RCLError

    context = Context()
    with pytest.raises(RCLError, match='Couldn'):
        rclpy.init(args=['x', '--ros-args', '-p', 'no_value_here'], context=context)


def test_rcutils_log_is_the_call_under_the_nodes_logger(ros_domain: None) -> None:
    import rclpy
    from rclpy.logging import LoggingSeverity

    from pneumatic_arc.nodes.rclpy_compat import rcutils_log

    log = rcutils_log()
    assert callable(log)
    node = rclpy.create_node('test_rcutils_log')
    # the signature LoopLogger calls: severity, logger name, message, function, file, line
    log(LoggingSeverity.DEBUG, node.get_logger().name, 'not shown at INFO', 'test', __file__, 0)
    node.destroy_node()


def test_a_detached_subscription_leaves_the_nodes_list_and_comes_back(ros_domain: None) -> None:
    import rclpy
    from std_msgs.msg import Int32

    from pneumatic_arc.nodes.rclpy_compat import detach_subscription, reattach_subscriptions

    node = rclpy.create_node('test_detach')
    sub = node.create_subscription(Int32, 'numbers', lambda _m: None, 10)
    assert sub in list(node.subscriptions)
    detach_subscription(node, sub)
    assert sub not in list(node.subscriptions)  # what every executor reads
    with pytest.raises(RuntimeError, match='rclpy 7'):
        detach_subscription(node, sub)  # twice: it is not listed any more
    reattach_subscriptions(node, [sub, sub])
    assert list(node.subscriptions).count(sub) == 1
    node.destroy_node()

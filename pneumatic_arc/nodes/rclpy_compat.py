"""Every use of rclpy's private API, in one place, each with a test (``test/test_rclpy_compat.py``).

rclpy 7 (Jazzy, the wheels in ``requirements.txt``) offers no public way to do these four things;
an rclpy that changes any of them fails its test here, not a session:

- :func:`parameter_overrides`: what ``-p`` and ``--params-file`` gave a node, before it declares
  anything (``Node._parameter_overrides``). A start-up error quotes the value given; the check
  for parameters nobody declares reads the names.
- :data:`RCLError`: the exception ``rclpy.init`` raises for ROS arguments rcl refuses
  (``rclpy._rclpy_pybind11``).
- :func:`rcutils_log`: the rcutils logging call under ``node.get_logger()`` without rclpy's
  caller inspection (``rclpy.impl.implementation_singleton``; :mod:`.loop_log`).
- :func:`detach_subscription` / :func:`reattach_subscriptions`: a subscription no executor calls
  back (``Node._subscriptions``, the list the executors read; :mod:`.inputs`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from rclpy._rclpy_pybind11 import RCLError
from rclpy.node import Node

__all__ = ['RCLError', 'detach_subscription', 'parameter_overrides', 'rcutils_log', 'reattach_subscriptions']


def parameter_overrides(node: Node) -> dict[str, Any]:
    """The node's start-up parameter values by name (``rclpy.parameter.Parameter``), declared or not."""
    overrides = getattr(node, '_parameter_overrides', None)
    if not isinstance(overrides, dict):
        msg = 'this rclpy keeps a node\'s parameter overrides elsewhere; pneumatic_arc needs rclpy 7 (Jazzy)'
        raise RuntimeError(msg)
    return overrides


def rcutils_log() -> Callable[..., None] | None:
    """rcutils' log call ``(severity, logger_name, message, function, file, line)``, or None."""
    try:
        from rclpy.impl.implementation_singleton import rclpy_implementation
        return rclpy_implementation.rclpy_logging_rcutils_log
    except (ImportError, AttributeError):
        return None


def _subscriptions(node: Node) -> list[Any]:
    listed = getattr(node, '_subscriptions', None)
    if not isinstance(listed, list):
        msg = 'this rclpy keeps a node\'s subscriptions elsewhere; pneumatic_arc.nodes.inputs needs rclpy 7 (Jazzy)'
        raise RuntimeError(msg)
    return listed


def detach_subscription(node: Node, subscription: Any) -> None:
    """Take ``subscription`` out of the list rclpy's executors (the EventsExecutor too) read a node's
    subscriptions from: it stays the node's in the ROS graph, and no executor calls it back."""
    listed = _subscriptions(node)
    if subscription not in listed:
        msg = 'this rclpy does not list a new subscription with its node; pneumatic_arc needs rclpy 7 (Jazzy)'
        raise RuntimeError(msg)
    listed.remove(subscription)


def reattach_subscriptions(node: Node, subscriptions: Sequence[Any]) -> None:
    """Give detached subscriptions back to their node, so ``destroy_node`` destroys them with the others."""
    listed = _subscriptions(node)
    listed.extend(s for s in subscriptions if s not in listed)

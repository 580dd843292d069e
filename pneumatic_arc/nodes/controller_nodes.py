"""The node class of each controller of the registry (:mod:`pneumatic_arc.control.registry`), by node name."""

from __future__ import annotations

from collections.abc import Callable

from rclpy.node import Node

from pneumatic_arc.control import registry
from pneumatic_arc.nodes.arc_node import ArcNode
from pneumatic_arc.nodes.motion_node import MotionArcNode, MotionPidNode
from pneumatic_arc.nodes.open_loop_node import OpenLoopNode
from pneumatic_arc.nodes.pid_node import PidNode

NODE_CLASSES: dict[str, Callable[[], Node]] = {'arc_node': ArcNode, 'pid_node': PidNode, 'open_loop_node': OpenLoopNode,
                                               'motion_arc_node': MotionArcNode, 'motion_pid_node': MotionPidNode}
"""Every controller's node class, under the executable's name the registry gives it."""


def node_class(controller: str, valve: registry.Valve) -> Callable[[], Node]:
    """The node class that runs ``controller`` on ``valve`` (ControllerError for a name that is not one)."""
    return NODE_CLASSES[registry.spec(controller, valve).node]

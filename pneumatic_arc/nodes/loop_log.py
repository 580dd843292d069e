"""Log lines from the control loop at what rcutils costs (:class:`LoopLogger`)."""

from __future__ import annotations

import os
import sys
from collections.abc import Callable

from rclpy.node import Node

from pneumatic_arc.nodes.rclpy_compat import rcutils_log


class LoopLogger:
    """Log lines written from the control loop, at what rcutils costs.

    rclpy's ``node.get_logger().info(...)`` finds its caller with ``inspect.getframeinfo`` on every
    call, which reads the caller's source lines: 360 µs of CPU a line on this machine, against 6 µs
    for the rcutils call under it (measured; ros2/rclpy#775). A progress line once a tenth of a
    session then cost the period it was written in its fresh command
    (docs/explanation/realtime.md). This logger calls rcutils directly with a call site named once,
    so the line reaches the console, ``/rosout`` and the log file as any of the node's lines do. Where this rclpy has
    no such call, it falls back on the node's logger.
    """

    def __init__(self, node: Node, function_name: str) -> None:
        from rclpy.logging import LoggingSeverity

        self._logger = node.get_logger()
        self._site = (function_name, os.path.abspath(sys.modules[type(node).__module__].__file__ or ''), 0)
        self._severity = {'info': LoggingSeverity.INFO, 'warning': LoggingSeverity.WARN,
                          'error': LoggingSeverity.ERROR}
        self._log: Callable[..., None] | None = rcutils_log()

    def __call__(self, level: str, message: str) -> None:
        """Log ``message`` at ``level`` ('info', 'warning' or 'error') if the node's logger is enabled for it."""
        severity = self._severity[level]
        if self._log is None:
            getattr(self._logger, level)(message)
        elif self._logger.is_enabled_for(severity):
            self._log(severity, self._logger.name, message, *self._site)



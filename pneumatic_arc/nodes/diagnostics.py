"""A node's health on /diagnostics, and the rate and staleness of its inputs."""

from __future__ import annotations

import math
import time
from collections.abc import Callable

from rclpy.node import Node
from rclpy.parameter import Parameter

from pneumatic_arc.nodes.messages import steady_clock
from pneumatic_arc.nodes.parameters import declare


class Diagnostics:
    """Publishes the node's health on /diagnostics once a second (diagnostic_msgs/DiagnosticArray).

    ``report`` returns (level, message, values): level 0 OK, 1 WARN, 2 ERROR.

    ``deferred``: a node of the control chain publishes its status when it is due and the node has
    just sent its command (:meth:`publish_if_due`, called at every answer), not whenever its timer
    fires: a publication costs about 60 µs, and one landing while the chain answers a sample made
    that period miss its fresh command (docs/explanation/realtime.md). The timer then only
    marks the status due, or publishes it itself where the node has not answered for
    ``DEFER_LIMIT_S`` (no input: it must still say so) or left the last one unsent.
    """

    DEFER_LIMIT_S = 0.05

    def __init__(self, node: Node, report: Callable[[], tuple[int, str, dict[str, str]]],
                 period_s: float = 1.0, *, deferred: bool = False) -> None:
        from diagnostic_msgs.msg import DiagnosticArray

        self.node = node
        self.report = report
        # deep enough that a slow monitor keeps every ERROR of a burst (a reliable writer keeps its last 100)
        self.pub = node.create_publisher(DiagnosticArray, '/diagnostics', 100)
        self.deferred = deferred
        self._due = False
        self._answered_at = -math.inf
        # on the steady clock: a status says how the node is doing in wall time, before /clock starts too
        node.create_timer(period_s, self._on_timer, clock=steady_clock())

    def publish_now(self) -> None:
        """Publish the status at once (an ERROR that ends the node must not wait for the timer)."""
        self._publish()

    def publish_if_due(self) -> None:
        """The node's answer is out (deferred): publish the status if it is due."""
        self._answered_at = time.monotonic()
        if self._due:
            self._publish()

    def _on_timer(self) -> None:
        if self.deferred and not self._due and time.monotonic() - self._answered_at < self.DEFER_LIMIT_S:
            self._due = True  # the node is answering: its next answer sends it
        else:
            self._publish()

    def _publish(self) -> None:
        self._due = False
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

        level, message, values = self.report()
        runtime = getattr(self.node, 'runtime', None)
        if runtime is not None:
            values = {**values, **runtime.values()}
        status = DiagnosticStatus(level=bytes([level]), name=self.node.get_name(), message=message,
                                  hardware_id='pneumatic_arc',
                                  values=[KeyValue(key=k, value=v) for k, v in values.items()])
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.node.get_clock().now().to_msg()
        self.pub.publish(array)


class RateCounter:
    """Steps and saturated steps over the last diagnostics period, and the wall time of the last input."""

    def __init__(self) -> None:
        self.steps = 0
        self.saturated = 0
        self.last_input = time.monotonic()
        self._since = time.monotonic()
        self.diagnostics: Diagnostics | None = None
        """The node's deferred /diagnostics (:func:`watch_inputs`): :meth:`answered` publishes it when due."""

    def answered(self) -> None:
        """The node's command for the period is out: its /diagnostics status goes now if it is due."""
        if self.diagnostics is not None:
            self.diagnostics.publish_if_due()

    def tick(self, saturated: bool = False) -> None:
        """Count one handled control period."""
        self.steps += 1
        self.saturated += int(saturated)
        self.last_input = time.monotonic()

    def report(self, stale_after_s: float) -> tuple[int, str, dict[str, str]]:
        """(level, message, values) for Diagnostics; resets the counters."""
        now = time.monotonic()
        span = max(now - self._since, 1e-9)
        values = {'rate_hz': f'{self.steps / span:.1f}',
                  'saturated_fraction': f'{self.saturated / self.steps:.3f}' if self.steps else 'n/a',
                  'seconds_since_input': f'{now - self.last_input:.2f}'}
        self.steps = self.saturated = 0
        self._since = now
        if now - self.last_input > stale_after_s:
            return 1, f'inputs stale for {now - self.last_input:.1f} s', values
        return 0, 'ok', values


Status = tuple[int, str, dict[str, str]]


def watch_inputs(node: Node, refine: Callable[[int, Status], Status] | None = None) -> RateCounter:
    """Declare ``input_timeout_s`` and report the node's rate and stale inputs on /diagnostics.

    ``refine(steps, status)`` may add to the status before it is published; ``steps`` are the
    periods handled since the last report. The status is deferred (:class:`Diagnostics`): the node
    calls the returned counter's :meth:`RateCounter.answered` once each period's answer is out.
    """
    timeout = {'s': declare(node, 'input_timeout_s', 0.5, 'inputs older than this are reported stale [s]',
                            read_only=False)}
    rate = RateCounter()

    def on_set(params: list[Parameter]) -> None:
        for p in params:
            if p.name == 'input_timeout_s':
                timeout['s'] = float(p.value)

    def report() -> Status:
        steps = rate.steps
        status = rate.report(timeout['s'])
        return refine(steps, status) if refine is not None else status

    node.add_post_set_parameters_callback(on_set)
    rate.diagnostics = Diagnostics(node, report, deferred=True)
    return rate


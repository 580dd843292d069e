"""What every node shares: parameters generated from the core's dataclasses, QoS, stamps, main().

Parameters: every field of a parameter dataclass becomes a ROS parameter with a descriptor
(description with the unit, range, read-only where asked). A set request is validated by
building the new dataclass (:func:`plant_sim.param_spec.with_overrides`); a bad value is
refused with that error as the reason, and an accepted one reaches the core from the next step.
"""

from __future__ import annotations

import dataclasses
import signal
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

import rclpy
from builtin_interfaces.msg import Time
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from plant_sim.param_spec import ParameterError, with_overrides

# Lockstep needs every sample: by default the sensor streams are reliable with a deep queue, which a
# best-effort subscriber (a plotting tool, a rig-side monitor) still accepts. In real time a late
# sample is worthless, so sessions there set every node's ``sensor_qos`` to best_effort.
SENSOR_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
READY_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL)
"""The recorder's one-off 'every topic matched' signal, kept for late subscribers."""
BEST_EFFORT_SENSOR_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT,
                                    history=HistoryPolicy.KEEP_LAST)
SENSOR_TOPICS = ('chamber_a/pressure', 'chamber_b/pressure', 'supply/pressure', 'chamber_b/pressure_true',
                 'cylinder/state', 'cylinder/state_true', 'chamber_b/pressure_estimate', 'supply/pressure_estimate',
                 '/clock')
"""The sensor streams (and their estimates); commands and references are always reliable."""
COMMAND_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
NANOSECONDS = 1_000_000_000


def stamp(ns: int) -> Time:
    """builtin_interfaces/Time from integer nanoseconds."""
    return Time(sec=ns // NANOSECONDS, nanosec=ns % NANOSECONDS)


def stamp_ns(t: Time) -> int:
    """Integer nanoseconds of a builtin_interfaces/Time."""
    return int(t.sec) * NANOSECONDS + int(t.nanosec)


def _descriptor(field: dataclasses.Field[Any], read_only: bool) -> ParameterDescriptor:
    meta = field.metadata
    unit = meta.get('unit', '')
    desc = ParameterDescriptor(description=f"{meta.get('doc', '')} [{unit}]" if unit else meta.get('doc', ''),
                               read_only=read_only)
    lo, hi = meta.get('lo'), meta.get('hi')
    if isinstance(field.default, (bool, str)):
        return desc
    if lo is not None and hi is not None:
        if isinstance(field.default, int):
            desc.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
        else:
            desc.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]
    return desc


class DataclassParameters:
    """Declares a dataclass's fields as parameters of ``node`` and keeps the validated value."""

    def __init__(self, node: Node, initial: Any, *, read_only: Sequence[str] = (),
                 on_change: Callable[[Any], None] | None = None) -> None:
        self.node = node
        self.value = initial
        self._on_change = on_change
        values = {}
        for f in dataclasses.fields(initial):
            declared = node.declare_parameter(f.name, getattr(initial, f.name), _descriptor(f, f.name in read_only))
            values[f.name] = declared.value
        try:
            self.value = with_overrides(initial, values, node.get_name())
        except ParameterError as exc:
            node.get_logger().fatal(str(exc))
            raise
        self._pending = self.value
        node.add_on_set_parameters_callback(self._validate)
        node.add_post_set_parameters_callback(self._apply)

    def _validate(self, params: list[Parameter]) -> SetParametersResult:
        names = {f.name for f in dataclasses.fields(self.value)}
        changes = {p.name: p.value for p in params if p.name in names}
        if not changes:
            return SetParametersResult(successful=True)
        try:
            self._pending = with_overrides(self.value, changes, self.node.get_name())
        except ParameterError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _apply(self, params: list[Parameter]) -> None:
        names = {f.name for f in dataclasses.fields(self.value)}
        if not any(p.name in names for p in params):
            return
        self.value = self._pending
        if self._on_change is not None:
            self._on_change(self.value)


def sensor_qos(node: Node) -> QoSProfile:
    """The QoS of this node's sensor streams, from its read-only parameter ``sensor_qos``."""
    choice = declare(node, 'sensor_qos', 'reliable', 'sensor streams: reliable (lockstep) | best_effort (real time)')
    if choice not in ('reliable', 'best_effort'):
        msg = f"sensor_qos must be 'reliable' or 'best_effort', not {choice!r}."
        raise ValueError(msg)
    return SENSOR_QOS if choice == 'reliable' else BEST_EFFORT_SENSOR_QOS


def declare(node: Node, name: str, default: Any, description: str, *, read_only: bool = True) -> Any:
    """Declare one plain parameter and return its value."""
    return node.declare_parameter(name, default, ParameterDescriptor(description=description,
                                                                    read_only=read_only)).value


def run_node(factory: Callable[[], Node], args: list[str] | None = None) -> int:
    """rclpy.init, build the node, spin an EventsExecutor with spin_once until shutdown, clean exit.

    SIGTERM is turned into a normal shutdown, so a session can stop every node the same way.
    """
    from rclpy.experimental import EventsExecutor

    rclpy.init(args=sys.argv if args is None else args)
    stop = {'now': False}

    def on_signal(_sig: int, _frame: object) -> None:
        stop['now'] = True

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    node = None
    status = 0
    try:
        node = factory()
        executor = EventsExecutor()
        executor.add_node(node)
        while not stop['now'] and not getattr(node, 'finished', False):
            executor.spin_once(timeout_sec=0.1)
        finish = getattr(node, 'close', None)
        if callable(finish):
            finish()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ParameterError, ValueError) as exc:
        print(f'{sys.argv[0]}: error: {exc}', file=sys.stderr)
        status = 2
    finally:
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return status


class StampSync:
    """Gathers one control period's inputs by header stamp and calls back once per stamp.

    A message for a stamp already handled is a duplicate (the plant re-sends a step that got no
    answer): ``put`` returns False for it, and the node re-publishes what it answered before
    instead of computing again, so a re-send never changes a controller's state.
    """

    def __init__(self, names: Sequence[str], callback: Callable[[int, dict[str, Any]], None]) -> None:
        self.names = frozenset(names)
        self.callback = callback
        self.pending: dict[int, dict[str, Any]] = {}
        self.last_done = -1

    def put(self, name: str, ns: int, msg: Any) -> bool:
        """File one input; False when its stamp was handled already."""
        if ns <= self.last_done:
            return False
        slot = self.pending.setdefault(ns, {})
        slot[name] = msg
        if slot.keys() >= self.names:
            for old in [s for s in self.pending if s <= ns]:
                del self.pending[old]
            self.last_done = ns
            self.callback(ns, slot)
        return True


class Diagnostics:
    """Publishes the node's health on /diagnostics once a second (diagnostic_msgs/DiagnosticArray).

    ``report`` returns (level, message, values): level 0 OK, 1 WARN, 2 ERROR.
    """

    def __init__(self, node: Node, report: Callable[[], tuple[int, str, dict[str, str]]],
                 period_s: float = 1.0) -> None:
        from diagnostic_msgs.msg import DiagnosticArray

        self.node = node
        self.report = report
        self.pub = node.create_publisher(DiagnosticArray, '/diagnostics', 10)
        node.create_timer(period_s, self._publish)

    def _publish(self) -> None:
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

        level, message, values = self.report()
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


class LatencyHistogram:
    """Latencies in 10 µs bins up to 1 s (and an overflow bin): constant memory over any run length."""

    BIN_S = 1e-5
    BINS = 100_000

    def __init__(self) -> None:
        import numpy as np

        self.counts = np.zeros(self.BINS + 1, dtype=np.int64)
        self.total = 0

    def add(self, seconds: float) -> None:
        """Count one latency."""
        self.counts[min(int(seconds / self.BIN_S), self.BINS)] += 1
        self.total += 1

    def percentile_ms(self, q: float) -> float | None:
        """The q-th percentile [ms] (upper edge of its bin), None before any sample."""
        if not self.total:
            return None
        import numpy as np

        index = int(np.searchsorted(np.cumsum(self.counts), q / 100.0 * self.total))
        return (index + 1) * self.BIN_S * 1e3


class StampedAnswers:
    """One control period's inputs in (by stamp), the node's answer out, and the same answer again
    for a re-sent step: what every node between the plant and the valves does.

    ``on_step(ns, inputs)`` computes the answer as (publisher, message) pairs; it is published
    once, and re-published whenever an input for the stamp just handled arrives again.
    """

    def __init__(self, names: Sequence[str], on_step: Callable[[int, dict[str, Any]], list[tuple[Any, Any]]]) -> None:
        self.sync = StampSync(names, self._step)
        self._on_step = on_step
        self.answer: list[tuple[Any, Any]] = []

    def callback(self, key: str) -> Callable[[Any], None]:
        """The subscription callback for input ``key``."""
        return lambda msg: self.put(key, msg)

    def put(self, key: str, msg: Any) -> None:
        """File one stamped input; answer a duplicate of the last step with the last answer."""
        ns = stamp_ns(msg.header.stamp)
        if not self.sync.put(key, ns, msg) and ns == self.sync.last_done:
            self.publish()

    def _step(self, ns: int, inputs: dict[str, Any]) -> None:
        self.answer = self._on_step(ns, inputs)
        self.publish()

    def publish(self) -> None:
        """(Re-)publish the last answer."""
        for publisher, message in self.answer:
            publisher.publish(message)


Status = tuple[int, str, dict[str, str]]


def watch_inputs(node: Node, refine: Callable[[int, Status], Status] | None = None) -> RateCounter:
    """Declare ``input_timeout_s`` and report the node's rate and stale inputs on /diagnostics.

    ``refine(steps, status)`` may add to the status before it is published; ``steps`` are the
    periods handled since the last report.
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
    Diagnostics(node, report)
    return rate

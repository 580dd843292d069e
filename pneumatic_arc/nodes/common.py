"""What every node shares: parameters generated from the core's dataclasses, QoS, stamps, main().

Parameters: every field of a parameter dataclass becomes a ROS parameter with a descriptor
(description with the unit, range, read-only where asked). A set request is validated by
building the new dataclass (:func:`plant_sim.param_spec.with_overrides`); a bad value is
refused with that error as the reason, and an accepted one reaches the core from the next step.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import os
import signal
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import rclpy
from builtin_interfaces.msg import Time
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from plant_sim.param_spec import ParameterError, with_overrides
from pneumatic_arc import strict_json
from pneumatic_arc.cdr import Codec
from pneumatic_arc.realtime import CpuMeter, RealtimeReport, RealtimeRequest, set_up
from pneumatic_arc.rig.backend import RigError

if TYPE_CHECKING:
    from pneumatic_arc.nodes.intra_process import IntraProcess

# Lockstep needs every sample: by default the sensor streams are reliable with a deep queue, which a
# best-effort subscriber (a plotting tool, a rig-side monitor) still accepts. In real time a late
# sample is worthless, so sessions there set every node's ``sensor_qos`` to best_effort.
SENSOR_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
READY_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL)
"""The recorder's one-off 'every topic matched' signal, kept for late subscribers."""
BEST_EFFORT_SENSOR_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT,
                                    history=HistoryPolicy.KEEP_LAST)
"""Real time: a node of the control chain that falls behind sees only the newest sample, never a
backlog of stale ones (a command computed from a sample 100 ms old is worse than none)."""
RECORDER_BEST_EFFORT_QOS = QoSProfile(depth=200, reliability=ReliabilityPolicy.BEST_EFFORT,
                                      history=HistoryPolicy.KEEP_LAST)
"""Real time, the recorder: it may fall behind for a moment and catch up; it keeps what it can."""
REALTIME_TOPIC = 'session/realtime'
"""Latched, one message per process: the real-time set-up it asked for and got (RealtimeReport)."""
REALTIME_QOS = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL)
"""A subscriber of ``session/realtime``: the latched message of every process of a session."""
SAMPLE = Codec('RigSample')
ESTIMATES, VALVE = Codec('PressureEstimates'), Codec('ValveCommand')
"""The per-period messages' CDR codecs (the controllers' states have theirs in their nodes)."""
SENSOR_TOPICS = ('rig/sample', 'rig/truth', 'estimator/pressures', '/clock')
"""The sensor streams (and their estimates): their QoS follows ``sensor_qos``."""
COMMAND_TOPICS = ('valve_a/command', 'valve_b/command')
"""The valve commands: their QoS follows ``command_qos``; states and references are always reliable."""
PREVIEW_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
"""The reference preview: a few messages a second, kept for a controller that joins late."""
COMMAND_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
"""Valve commands with ``command_qos`` reliable (lockstep), published and recorded: a subscriber that
matches a publisher late (the recorder, when a controller was restarted and its new process answers at
once) still gets the last thousand. A volatile publisher (``ros2 topic pub``) reaches the bridge but not
the recorder."""
STATE_QOS = COMMAND_QOS
"""The controllers' states (ten periods a message): the same, reliable and transient local, in every mode."""
COMMAND_IN_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
"""The bridge's valve-command subscription: volatile, a command is for its own period, never replayed."""
BEST_EFFORT_COMMAND_QOS = RECORDER_BEST_EFFORT_QOS
"""Real time (``command_qos`` best_effort), the controllers' publishers and the recorder: a reliable writer
costs its process a heartbeat and its DDS event thread a wake-up on every message, and the readers
acknowledgements; a command that is late at the rig's deadline is worthless, and the bridge applies the
newest there anyway (README, "Through the node graph")."""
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
            declared = declare_checked(node, f.name, getattr(initial, f.name), _descriptor(f, f.name in read_only))
            values[f.name] = declared.value
        try:
            self.value = with_overrides(initial, values, node.get_name())
        except ParameterError as exc:  # one sentence, exit 2: name the node whichever rule refused it
            text = str(exc).removeprefix(f'{type(initial).__name__}: ')
            raise ParameterError(text if text.startswith(f'{node.get_name()}: ') else f'{node.get_name()}: {text}') \
                from None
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


def _reliable(node: Node, name: str, streams: str) -> bool:
    """The read-only parameter ``name`` (reliable | best_effort) of a kind of stream: True for reliable."""
    choice = declare(node, name, 'reliable', f'{streams}: reliable (lockstep) | best_effort (real time)')
    if choice not in ('reliable', 'best_effort'):
        msg = f"{node.get_name()}: {name} must be 'reliable' or 'best_effort', not {choice!r}."
        raise ValueError(msg)
    return bool(choice == 'reliable')


def sensor_qos(node: Node, *, recorder: bool = False) -> QoSProfile:
    """The QoS of this node's sensor streams, from its read-only parameter ``sensor_qos``."""
    if _reliable(node, 'sensor_qos', 'sensor streams'):
        return SENSOR_QOS
    return RECORDER_BEST_EFFORT_QOS if recorder else BEST_EFFORT_SENSOR_QOS


def command_qos(node: Node, *, bridge: bool = False) -> QoSProfile:
    """The QoS of this node's valve-command publishers or subscriptions, from its read-only parameter
    ``command_qos``: ``reliable`` (lockstep: every command, transient local for the recorder) or
    ``best_effort`` (real time). A best-effort bridge hears a reliable publisher too, never the reverse
    (rclpy then warns of incompatible QoS): the session sets every node alike."""
    if _reliable(node, 'command_qos', 'valve commands'):
        return COMMAND_IN_QOS if bridge else COMMAND_QOS
    return BEST_EFFORT_SENSOR_QOS if bridge else BEST_EFFORT_COMMAND_QOS


def declare(node: Node, name: str, default: Any, description: str, *, read_only: bool = True) -> Any:
    """Declare one plain parameter and return its value."""
    return declare_checked(node, name, default, ParameterDescriptor(description=description,
                                                                    read_only=read_only)).value


def declare_checked(node: Node, name: str, default: Any, descriptor: ParameterDescriptor) -> Parameter:
    """``node.declare_parameter``, with a value of the wrong type or out of the descriptor's range
    given at start-up (``-p name:=value``) turned into one sentence (a ValueError, exit 2)."""
    from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException

    given = node._parameter_overrides.get(name)  # what -p or a parameter file said, before it is refused
    value = f' = {given.value!r}' if given is not None else ''
    try:
        return node.declare_parameter(name, default, descriptor)
    except InvalidParameterTypeException:
        hint = ' (write 5.0, not 5, for a float)' if isinstance(default, float) else ''
        if isinstance(default, str) and given is not None:
            hint = f' (a number or a boolean is read as one: quote it, {name}:="\'{given.value}\'")'
        msg = (f'{node.get_name()}: parameter {name}{value} must be a {type(default).__name__} like the default '
               f'{default!r}{hint}.')
        raise ValueError(msg) from None
    except InvalidParameterValueException as exc:
        ranges = list(descriptor.floating_point_range) + list(descriptor.integer_range)
        allowed = f'it must be within {ranges[0].from_value:g}..{ranges[0].to_value:g}' if ranges else str(exc)
        about = f' ({descriptor.description})' if descriptor.description else ''
        msg = f'{node.get_name()}: parameter {name}{value} is refused: {allowed}{about}.'
        raise ValueError(msg) from None


class Runtime:
    """Every node's process-level parameters: its real-time set-up and where its statistics go.

    ``realtime_priority``, ``background``, ``lock_memory``, ``freeze_gc``, ``cpu_affinity``,
    ``timer_slack_ns`` (read-only) choose the set-up of :mod:`pneumatic_arc.realtime`; ``stats_file`` gets the
    node's statistics (CPU per period in steady state, what the set-up got, and what the node
    adds) as JSON at the end.
    """

    def __init__(self, node: Node) -> None:
        self.node = node
        priority = declare(node, 'realtime_priority', 0, 'SCHED_FIFO priority of the loop thread, 0: off')
        background = declare(node, 'background', False,
                             'SCHED_IDLE for every thread: only CPU time no other thread wants (a recorder)')
        lock = declare(node, 'lock_memory', False, 'mlockall the process (no page faults in the loop)')
        freeze = declare(node, 'freeze_gc', True, 'gc.freeze() after start-up and a high gen-0 threshold')
        cpus = declare(node, 'cpu_affinity', '', 'CPUs for the process, e.g. "1" or "0,1"; empty: all')
        slack = declare(node, 'timer_slack_ns', RealtimeRequest.timer_slack_ns,
                        'how late the kernel may end the loop thread\'s timed waits [ns]; 0: the system\'s (50 000)')
        self.stats_file = declare(node, 'stats_file', '', 'write this node\'s statistics (JSON) here at the end')
        try:
            wanted = tuple(int(c) for c in str(cpus).replace(' ', '').split(',') if c)
        except ValueError:
            msg = f'{node.get_name()}: cpu_affinity = {cpus!r} is not a comma-separated list of CPU numbers.'
            raise ValueError(msg) from None
        try:
            self.request = RealtimeRequest(priority=int(priority), lock_memory=bool(lock), freeze_gc=bool(freeze),
                                           cpus=wanted, background=bool(background), timer_slack_ns=int(slack))
        except ValueError as exc:
            raise ValueError(f'{node.get_name()}: {exc}') from None
        self.report: RealtimeReport | None = None
        self.cpu = CpuMeter()
        self.extra: Callable[[], dict[str, Any]] | None = None

    def apply(self) -> RealtimeReport:
        """Set the process up as asked (once, after start-up); a refusal is logged once, not fatal.
        What the process got goes out on the latched ``session/realtime`` (the recorder keeps it)."""
        from std_msgs.msg import String

        self.report = set_up(self.request)
        for what in self.report.refused:
            self.node.get_logger().warning(f'real-time set-up refused, carrying on without it: {what}')
        got = {'process': Path(sys.argv[0]).name, 'pid': os.getpid(), 'node': self.node.get_name(),
               **self.report.as_dict()}
        pub = self.node.create_publisher(String, REALTIME_TOPIC, READY_QOS)
        pub.publish(String(data=strict_json.dumps(got, default=str)))
        return self.report

    def values(self) -> dict[str, str]:
        """What the process got, for /diagnostics."""
        r = self.report
        if r is None:
            return {}
        return {'scheduler': f'{r.scheduler}' + (f' {r.priority}' if r.priority else ''),
                'memory_locked': str(r.memory_locked), 'gc_frozen': str(r.gc_frozen),
                'timer_slack_ns': str(r.timer_slack_ns),
                'cpu_ms_per_period': 'n/a' if self.cpu.ms_per_period is None else f'{self.cpu.ms_per_period:.3f}'}

    def write_stats(self) -> None:
        """The statistics file, if one was asked for."""
        if not self.stats_file:
            return
        stats: dict[str, Any] = {'node': self.node.get_name(), 'cpu_ms_per_period': self.cpu.ms_per_period,
                                 'cpu_periods': self.cpu.periods,
                                 'realtime': self.report.as_dict() if self.report else None}
        if self.extra is not None:
            stats.update(self.extra())
        Path(self.stats_file).write_text(strict_json.dumps(stats, indent=2, default=str) + '\n')


def spin(nodes: Sequence[Node], stop: dict[str, bool], until: Callable[[], bool],
         intra: IntraProcess | None = None) -> None:
    """Spin every node on one EventsExecutor until ``stop['now']`` or ``until()``.

    A node with a wall-clock loop (the bridge in real time) has ``next_deadline()`` (monotonic
    seconds) and ``on_deadline()``: the executor handles callbacks as they come up to the earliest
    deadline (``spin_once`` with the time left as timeout), and never busy-waits. The deadline is
    worked out once per round, not after every callback, and ``until()`` and ``stop`` are looked
    at between rounds, at most 0.1 s apart: a callback costs one trip through this loop, about a
    dozen a period composed (README, "Through the node graph"). A callback that moves its node's
    deadline earlier calls the node's ``wake_loop()`` (set here), which ends the round. A bridge
    whose backend blocks on a socket has ``should_wait()`` and ``wait_backend()``: while it has
    nothing of the period left to do, the loop runs what is ready in the executor and then blocks
    in the socket, so the next sample is published by this thread the moment it is there (a
    receiving thread of its own would first have to win the interpreter from this one).
    ``spin_until_future_complete`` would handle a round in one call, but it leaks 24-32 bytes a
    call in this rclpy (1.9 MiB a minute at 1 kHz in a soak, measured), so it is not used.
    ``intra`` (an :class:`~pneumatic_arc.nodes.intra_process.IntraProcess`, composed) has the
    callbacks it queued run before anything waits, a budget of them between two turns of the
    executor (a lockstep session would otherwise run to its end without one).
    """
    from rclpy.experimental import EventsExecutor

    executor = EventsExecutor()
    for node in nodes:
        executor.add_node(node)
    woken = [False]

    def wake_loop() -> None:
        woken[0] = True

    clocked: list[Any] = [n for n in nodes if hasattr(n, 'next_deadline')]
    for n in clocked:
        n.wake_loop = wake_loop
    waiter: Any = next((n for n in nodes if hasattr(n, 'should_wait')), None)
    composed = len(nodes) > 1
    spun = False
    """The executor ran since the waiter last blocked (alone in its process, that is enough)."""
    monotonic = time.monotonic
    while not stop['now'] and not until():
        deadline = monotonic() + 0.1
        for n in clocked:
            deadline = min(deadline, n.next_deadline())
        while not woken[0] and (timeout := deadline - monotonic()) > 0.0:
            if intra is not None and intra.pending:
                intra.drain()
                if intra.pending:  # the budget ran out: the executor's turn (else the branches below give it)
                    executor.spin_once(timeout_sec=0.0)
                spun = True
            elif waiter is None or not waiter.should_wait():
                executor.spin_once(timeout_sec=timeout)
                spun = True
            else:
                if composed or not spun:
                    # what is ready runs first: composed, the recorder's turn at the period's commands; alone,
                    # where no command came through the executor since the last sample (a deactivated bridge,
                    # a graph that does not answer), its services, timers and the commands it drops (spun only
                    # every 10 ms, their queue outgrew the executor)
                    executor.spin_once(timeout_sec=0.0)
                spun = False
                waiter.wait_backend(deadline)
        woken[0] = False
        now = monotonic()
        for n in clocked:
            if now >= n.next_deadline():
                n.on_deadline()


def stop_on_signals() -> dict[str, bool]:
    """SIGTERM and SIGINT set the returned flag: every node stops the same way."""
    stop = {'now': False}

    def on_signal(_sig: int, _frame: object) -> None:
        stop['now'] = True

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    return stop


def start_error(exc: Exception) -> int:
    """A user's mistake at start-up (a bad parameter, a scenario file): one sentence, exit 2."""
    prog = Path(sys.argv[0]).name
    text = str(exc).removeprefix(f'{prog}: ')  # a message that names the node already names the program
    print(f'{prog}: error: {text}', file=sys.stderr)
    return 2


def init(args: list[str]) -> int:
    """``rclpy.init``; ROS arguments rcl cannot parse (``-p name:=`` with no value) are a start error:
    returns 2 after saying so, 0 when initialised."""
    from rclpy._rclpy_pybind11 import RCLError

    for flag, rule in itertools.pairwise(args):
        if flag in ('-p', '--param') and rule.endswith(':='):
            return start_error(ValueError(f'{flag} {rule} gives {rule[:-2]} no value; write {rule}VALUE '
                                          f"(an empty string is {rule}'')"))
    try:
        rclpy.init(args=args)
    except RCLError as exc:
        said = str(exc).split(', at ')[0].removeprefix('failed to initialize rcl: ')
        return start_error(ValueError(f'the ROS arguments are refused: {said}'))
    return 0


def run_node(factory: Callable[[], Node], args: list[str] | None = None) -> int:
    """rclpy.init, build the node, set the process up, spin until shutdown, clean exit."""
    if init(sys.argv if args is None else args):
        return 2
    stop = stop_on_signals()
    node = None
    status = 0
    try:
        node = factory()
        runtime: Runtime | None = getattr(node, 'runtime', None)
        if runtime is not None:
            runtime.apply()
        spin([node], stop, lambda: bool(getattr(node, 'finished', False)))
        finish = getattr(node, 'close', None)
        if callable(finish):
            finish()
        if runtime is not None:
            runtime.write_stats()
        status = int(getattr(node, 'exit_status', 0))
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ParameterError, ValueError, RigError) as exc:
        status = start_error(exc)
    finally:
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return status


class LoopLogger:
    """Log lines written from the control loop, at what rcutils costs.

    rclpy's ``node.get_logger().info(...)`` finds its caller with ``inspect.getframeinfo`` on every
    call, which reads the caller's source lines: 360 µs of CPU a line on this machine, against 6 µs
    for the rcutils call under it (measured; rclpy issue 775). A progress line once a tenth of a
    session then cost the period it was written in its fresh command (README, "Through the node
    graph"). This logger calls rcutils directly with a call site named once, so the line reaches
    the console, ``/rosout`` and the log file as any of the node's lines do. Where this rclpy has
    no such call, it falls back on the node's logger.
    """

    def __init__(self, node: Node, function_name: str) -> None:
        from rclpy.logging import LoggingSeverity

        self._logger = node.get_logger()
        self._site = (function_name, os.path.abspath(sys.modules[type(node).__module__].__file__ or ''), 0)
        self._severity = {'info': LoggingSeverity.INFO, 'warning': LoggingSeverity.WARN,
                          'error': LoggingSeverity.ERROR}
        try:
            from rclpy.impl.implementation_singleton import rclpy_implementation
            self._log: Callable[..., None] | None = rclpy_implementation.rclpy_logging_rcutils_log
        except (ImportError, AttributeError):
            self._log = None

    def __call__(self, level: str, message: str) -> None:
        """Log ``message`` at ``level`` ('info', 'warning' or 'error') if the node's logger is enabled for it."""
        severity = self._severity[level]
        if self._log is None:
            getattr(self._logger, level)(message)
        elif self._logger.is_enabled_for(severity):
            self._log(severity, self._logger.name, message, *self._site)


class Diagnostics:
    """Publishes the node's health on /diagnostics once a second (diagnostic_msgs/DiagnosticArray).

    ``report`` returns (level, message, values): level 0 OK, 1 WARN, 2 ERROR.

    ``deferred``: a node of the control chain publishes its status when it is due and the node has
    just sent its command (:meth:`publish_if_due`, called at every answer), not whenever its timer
    fires: a publication costs about 60 µs, and one landing while the chain answers a sample made
    that period miss its fresh command (README, "Through the node graph"). The timer then only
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
        node.create_timer(period_s, self._on_timer)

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


"""A node's per-period inputs: gathered by stamp, taken rather than called back, previewed.

:class:`StampedAnswers` answers a control period once all its inputs for one stamp are in (and
the same answer again for a re-sent step). :func:`taken_subscription` makes a subscription no
executor calls back, read when its node chooses (the recorder at each valve B command, the
simulated rig at each deadline). :class:`PreviewInput` holds the reference the trajectory node
hands ahead.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from typing import Any

from rclpy.node import Node
from rclpy.qos import QoSProfile

from pneumatic_arc.cdr import Codec
from pneumatic_arc.control import period_inputs as pi
from pneumatic_arc.experiment.preview import Preview, PreviewBuffer
from pneumatic_arc.nodes.messages import NANOSECONDS, stamp_ns
from pneumatic_arc.nodes.rclpy_compat import detach_subscription, reattach_subscriptions


class StampSync:
    """Gathers one control period's inputs by header stamp and calls back once per stamp.

    A message for a stamp already handled is a duplicate (the plant re-sends a step that got no
    answer): ``put`` returns False for it, and the node re-publishes what it answered before
    instead of computing again, so a re-send never changes a controller's state.
    """

    def __init__(self, names: Sequence[str], callback: Callable[[int, dict[str, Any]], None],
                 ready: Callable[[int], bool] | None = None) -> None:
        self.names = frozenset(names)
        self.callback = callback
        self.ready = ready
        self.pending: dict[int, dict[str, Any]] = {}
        self.last_done = -1

    def put(self, name: str, ns: int, msg: Any) -> bool:
        """File one input; False when its stamp was handled already."""
        if ns <= self.last_done:
            return False
        slot = self.pending.setdefault(ns, {})
        slot[name] = msg
        self._fire(ns, slot)
        return True

    def retry(self) -> None:
        """Answer complete stamps that waited for ``ready`` (a reference preview that came later)."""
        for ns in sorted(self.pending):
            if ns in self.pending:
                self._fire(ns, self.pending[ns])

    def _fire(self, ns: int, slot: dict[str, Any]) -> None:
        if slot.keys() >= self.names and (self.ready is None or self.ready(ns)):
            for old in [s for s in self.pending if s <= ns]:
                del self.pending[old]
            self.last_done = ns
            self.callback(ns, slot)


class StampedAnswers:
    """One control period's inputs in (by stamp), the node's answer out, and the same answer again
    for a re-sent step: what every node between the plant and the valves does.

    Inputs arrive as raw CDR (``raw=True`` subscriptions) and are unpacked by their
    :class:`~pneumatic_arc.cdr.Codec`; ``on_step(ns, inputs)`` returns the answer as (publisher,
    CDR bytes) pairs. It is published once, and re-published whenever an input for the stamp just
    handled arrives again.
    """

    def __init__(self, names: Sequence[str], on_step: Callable[[int, dict[str, Any]], list[tuple[Any, bytes]]],
                 ready: Callable[[int], bool] | None = None, after: Callable[[int], None] | None = None) -> None:
        self.sync = StampSync(names, self._step, ready)
        self._on_step = on_step
        self._after = after
        """Called with the stamp once a step's answer is out (not on a re-publication): the node's work
        that the control chain does not wait for."""
        self.answer: list[tuple[Any, bytes]] = []

    def callback(self, key: str, codec: Codec) -> Callable[[bytes], None]:
        """The raw subscription callback for input ``key``."""
        unpack = codec.unpack
        return lambda data: self.put(key, *unpack(data))

    def put(self, key: str, ns: int, values: Any) -> None:
        """File one stamped input; answer a duplicate of the last step with the last answer."""
        if not self.sync.put(key, ns, values) and ns == self.sync.last_done:
            self.publish()

    def _step(self, ns: int, inputs: dict[str, Any]) -> None:
        self.answer = self._on_step(ns, inputs)
        self.publish()
        if self._after is not None:
            self._after(ns)

    def publish(self) -> None:
        """(Re-)publish the last answer."""
        for publisher, data in self.answer:
            publisher.publish(data)


def taken_subscription(node: Node, msg_type: Any, topic: str, qos: QoSProfile) -> Any:
    """A raw subscription of ``node`` that no executor calls back: what it receives waits in its
    queue until taken (:func:`take_raw`), and wakes nobody.

    rclpy's executors, the EventsExecutor too, find a node's subscriptions in its
    subscription list (rclpy 7, Jazzy; :mod:`.rclpy_compat`); this one is created as usual and then taken out of
    that list, so it is still the node's subscription in the ROS graph (``ros2 node info``) and its
    QoS events are still handled. :func:`give_back` returns it before the node is destroyed.
    ``test_inputs.py`` checks this against the EventsExecutor.
    """
    sub = node.create_subscription(msg_type, topic, _never_called, qos, raw=True)
    detach_subscription(node, sub)
    taken = getattr(node, 'taken_subscriptions', None)
    if taken is None:
        taken = []
        setattr(node, 'taken_subscriptions', taken)  # noqa: B010 (what IntraProcess.wire looks for)
    taken.append(sub)
    return sub


def give_back(node: Node, subscriptions: Sequence[Any]) -> None:
    """Return subscriptions made by :func:`taken_subscription` to their node (``destroy_node``
    then destroys them with the others)."""
    reattach_subscriptions(node, subscriptions)


def _never_called(_data: bytes) -> None:
    """The callback of a taken subscription: no executor sees it."""


def _take_raw(subscription: Any, when: str) -> Iterator[tuple[bytes, int]]:
    """Every message waiting in a raw subscription's queue, oldest first, with its ``when`` time of
    the middleware's message info. What the process's own publishers handed over
    (:mod:`pneumatic_arc.nodes.intra_process`) comes first, with the time of the hand-over, which is
    both its publication and its receipt."""
    local = getattr(subscription, 'intra_process_queue', None)
    while local:
        yield local.popleft()
    handle = subscription.handle
    with handle:
        while (got := handle.take_message(subscription.msg_type, True)) is not None:
            yield got[0], got[1][when]


def take_raw_received(subscription: Any) -> Iterator[tuple[bytes, int]]:
    """Every message waiting in a raw subscription's queue, oldest first, as CDR bytes with the time
    the middleware received it (``received_timestamp``: wall clock, ns since the epoch)."""
    return _take_raw(subscription, 'received_timestamp')


def take_raw_sent(subscription: Any) -> Iterator[tuple[bytes, int]]:
    """The same with the time its publisher's middleware sent it (``source_timestamp``: the
    publisher's wall clock, ns since the epoch)."""
    return _take_raw(subscription, 'source_timestamp')


def take_raw(subscription: Any) -> Iterator[bytes]:
    """Every message waiting in a raw subscription's queue, oldest first, as CDR bytes."""
    for data, _ in take_raw_received(subscription):
        yield data


def estimates_into(inputs: Any, est: Any) -> None:
    """One estimator/pressures message (its codec's view) into a period's input vector
    (:mod:`pneumatic_arc.control.period_inputs`): the readings it passes on and the estimates."""
    inputs[pi.P_A_M], inputs[pi.P_B_M] = est.measured_pressure_a_pa, est.measured_pressure_b_pa
    inputs[pi.X_M], inputs[pi.V_M] = est.position_m, est.velocity_m_per_s
    inputs[pi.P_B], inputs[pi.DP_B] = est.chamber_b_pressure_pa, est.chamber_b_rate_pa_per_s
    inputs[pi.P_S] = est.supply_pressure_pa
    inputs[pi.P_A], inputs[pi.DP_A] = est.chamber_a_pressure_pa, est.chamber_a_rate_pa_per_s
    inputs[pi.X], inputs[pi.V] = est.position_estimate_m, est.velocity_estimate_m_per_s
    inputs[pi.A] = est.acceleration_estimate_m_per_s2


class PreviewInput:
    """A controller's reference/preview subscription: previews in, the reference at a stamp out."""

    def __init__(self) -> None:
        self.buffer = PreviewBuffer()

    def callback(self, io: StampedAnswers) -> Callable[[Any], None]:
        """The subscription callback: take the preview, then answer steps that waited for it."""
        def on_preview(msg: Any) -> None:
            period_ns = int(msg.sample_period.sec) * NANOSECONDS + int(msg.sample_period.nanosec)
            self.buffer.add(Preview(stamp_ns(msg.header.stamp), period_ns, msg.pressure_pa, msg.rate_pa_per_s,
                                    msg.position_m, msg.velocity_m_per_s, msg.acceleration_m_per_s2,
                                    msg.jerk_m_per_s3))
            io.sync.retry()

        return on_preview

    def covers(self, ns: int, *, ahead: bool = False) -> bool:
        """True when a preview holds the reference at stamp ``ns`` (``ahead``: a later stamp than the
        period being answered, looked at without letting go of what lies before it)."""
        return self.buffer.sample(ns, ahead=ahead) is not None

    def sample(self, ns: int) -> tuple[float, float, float, float, float, float]:
        """(p_bd, dp_bd/dt, x_d, v_d, a_d, jerk) at ``ns``; only for a stamp ``covers`` accepted."""
        value = self.buffer.sample(ns)
        assert value is not None
        return value

    def rate_ahead(self, ns: int, fallback: float) -> float:
        """dp_bd/dt at a later stamp ``ns`` (a controller's feed-forward lead), ``fallback`` where
        no preview reaches that far yet (a late preview in real time; never in lockstep)."""
        value = self.buffer.sample(ns, ahead=True)
        return fallback if value is None else value[1]

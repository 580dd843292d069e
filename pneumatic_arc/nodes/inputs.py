"""A node's per-period inputs: gathered by stamp, taken rather than called back, previewed.

:class:`StampedAnswers` answers a control period once all its inputs for one stamp are in (and
the same answer again for a re-sent step). :class:`PacedInputs` takes the inputs that reach the
process before the one that paces it, so the process wakes once a period. :class:`PreviewInput`
holds the reference the trajectory node hands ahead.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from typing import Any

from rclpy.node import Node
from rclpy.qos import QoSProfile

from pneumatic_arc.cdr import Codec
from pneumatic_arc.experiment.preview import Preview, PreviewBuffer
from pneumatic_arc.nodes.common import NANOSECONDS, stamp_ns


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
                 ready: Callable[[int], bool] | None = None) -> None:
        self.sync = StampSync(names, self._step, ready)
        self._on_step = on_step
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

    def publish(self) -> None:
        """(Re-)publish the last answer."""
        for publisher, data in self.answer:
            publisher.publish(data)


def taken_subscription(node: Node, msg_type: Any, topic: str, qos: QoSProfile) -> Any:
    """A raw subscription of ``node`` that no executor calls back: what it receives waits in its
    queue until taken (:func:`take_raw`), and wakes nobody.

    rclpy's executors, the EventsExecutor too, find a node's subscriptions in its
    ``_subscriptions`` list (rclpy 7, Jazzy); this one is created as usual and then taken out of
    that list, so it is still the node's subscription in the ROS graph (``ros2 node info``) and its
    QoS events are still handled. :func:`give_back` returns it before the node is destroyed.
    ``test_inputs.py`` checks this against the EventsExecutor.
    """
    sub = node.create_subscription(msg_type, topic, _never_called, qos, raw=True)
    listed = getattr(node, '_subscriptions', None)
    if not isinstance(listed, list) or sub not in listed:
        msg = 'this rclpy keeps a node\'s subscriptions elsewhere; pneumatic_arc.nodes.inputs needs rclpy 7 (Jazzy)'
        raise RuntimeError(msg)
    listed.remove(sub)
    return sub


def give_back(node: Node, subscriptions: Sequence[Any]) -> None:
    """Return subscriptions made by :func:`taken_subscription` to their node (``destroy_node``
    then destroys them with the others)."""
    node._subscriptions.extend(s for s in subscriptions if s not in node._subscriptions)


def _never_called(_data: bytes) -> None:
    """The callback of a taken subscription: no executor sees it."""


def take_raw_received(subscription: Any) -> Iterator[tuple[bytes, int]]:
    """Every message waiting in a raw subscription's queue, oldest first, as CDR bytes with the time
    the middleware received it (``received_timestamp``: wall clock, ns since the epoch)."""
    handle = subscription.handle
    with handle:
        while (got := handle.take_message(subscription.msg_type, True)) is not None:
            yield got[0], got[1]['received_timestamp']


def take_raw(subscription: Any) -> Iterator[bytes]:
    """Every message waiting in a raw subscription's queue, oldest first, as CDR bytes."""
    for data, _ in take_raw_received(subscription):
        yield data


class PacedInputs:
    """A node's inputs that reach its process before the one that paces its period, taken rather
    than called back: one wake-up a period instead of one a message.

    The controller and the trajectory node answer sample k once the Kalman node's estimates for k
    are in; those are sent after sample k reached every subscriber (the Kalman node answers it), so a
    callback for the sample would only wake the process once more for nothing. The sample's
    subscription is a :func:`taken_subscription`; the pacer's callback (the estimates') takes
    what it holds first. Should a taken input come after its pacer all the same (a datagram lost and
    sent again by a reliable writer), a 0.5 ms timer takes it while that step waits, and the node
    counts it (``late``).
    """

    RETRY_S = 0.0005
    DEPTH = 10
    """At least this deep, a taken input's queue: its pacer may come when the next sample is in too."""

    def __init__(self, node: Node, io: StampedAnswers) -> None:
        self.io = io
        self.node = node
        self.inputs: list[tuple[Any, str, Callable[[bytes], tuple[int, Any]]]] = []
        self.late = 0
        self._waiting: int | None = None
        self._retry = node.create_timer(self.RETRY_S, self._on_retry)
        self._retry.cancel()

    def taken(self, msg_type: Any, topic: str, key: str, codec: Codec, qos: QoSProfile) -> None:
        """Subscribe input ``key``; it is taken when the pacer comes."""
        if qos.depth < self.DEPTH:  # the pacer's keep-last 1 keeps the node off a backlog; this only waits for it
            qos = QoSProfile(depth=self.DEPTH, reliability=qos.reliability, history=qos.history,
                             durability=qos.durability)
        sub = taken_subscription(self.node, msg_type, topic, qos)
        self.inputs.append((sub, key, codec.unpack))

    def pacer(self, key: str, codec: Codec) -> Callable[[bytes], None]:
        """The raw callback of the input that paces the node: take the others, then file it."""
        unpack = codec.unpack

        def on_pacer(data: bytes) -> None:
            self.take()
            ns, values = unpack(data)
            self.io.put(key, ns, values)
            if self._incomplete(ns):
                self.late += 1
                self._waiting = ns
                self._retry.reset()
        return on_pacer

    def take(self) -> None:
        """File every taken input that has come."""
        for sub, key, unpack in self.inputs:
            for data in take_raw(sub):
                self.io.put(key, *unpack(data))

    def _incomplete(self, ns: int) -> bool:
        slot = self.io.sync.pending.get(ns)
        return slot is not None and not slot.keys() >= self.io.sync.names

    def _on_retry(self) -> None:
        self.take()
        if self._waiting is None or not self._incomplete(self._waiting):
            self._waiting = None
            self._retry.cancel()

    def destroy(self) -> None:
        """Before the node is destroyed: its taken subscriptions go with it."""
        give_back(self.node, [sub for sub, _, _ in self.inputs])


class PreviewInput:
    """A controller's reference/preview subscription: previews in, the reference at a stamp out."""

    def __init__(self) -> None:
        self.buffer = PreviewBuffer()

    def callback(self, io: StampedAnswers) -> Callable[[Any], None]:
        """The subscription callback: take the preview, then answer steps that waited for it."""
        def on_preview(msg: Any) -> None:
            period_ns = int(msg.sample_period.sec) * NANOSECONDS + int(msg.sample_period.nanosec)
            self.buffer.add(Preview(stamp_ns(msg.header.stamp), period_ns, msg.pressure_pa, msg.rate_pa_per_s,
                                    msg.position_m))
            io.sync.retry()

        return on_preview

    def covers(self, ns: int) -> bool:
        """True when a preview holds the reference at stamp ``ns``."""
        return self.buffer.sample(ns) is not None

    def sample(self, ns: int) -> tuple[float, float, float]:
        """(p_bd, dp_bd/dt, x_d) at ``ns``; only for a stamp ``covers`` accepted."""
        value = self.buffer.sample(ns)
        assert value is not None
        return value

    def rate_ahead(self, ns: int, fallback: float) -> float:
        """dp_bd/dt at a later stamp ``ns`` (a controller's feed-forward lead), ``fallback`` where
        no preview reaches that far yet (a late preview in real time; never in lockstep)."""
        value = self.buffer.sample(ns, ahead=True)
        return fallback if value is None else value[1]

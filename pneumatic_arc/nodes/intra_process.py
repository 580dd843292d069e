"""Intra-process delivery: the per-period topics between the nodes of one process, without the middleware.

rclcpp's components have it (``use_intra_process_comms``); rclpy has nothing of the kind. Through
the middleware a message costs its publisher 30-56 µs and every process it reaches 28-92 µs on
this machine, whatever its size (docs/graph.md, "What one period costs"), and composed, where publisher
and subscribers are one process, it pays both, plus a wake-up of the executor's thread by the
middleware's. :class:`IntraProcess` hands the message over inside the process instead, the way
rclcpp does, for the topics of :data:`WIRED` once every node of the process is built
(:meth:`IntraProcess.wire`):

- a publisher of the process delivers to the process's subscriptions of its topic itself: a
  callback subscription's callback is queued (:meth:`IntraProcess.drain`, called by the spin loop
  between the executor's turns, in the order of publication); a taken subscription
  (:func:`pneumatic_arc.nodes.inputs.taken_subscription`) gets the bytes in its own queue, read by
  :func:`~pneumatic_arc.nodes.inputs.take_raw_received` before the middleware's;
- the middleware carries a publication only when a subscriber outside the process is matched
  (``ros2 topic echo``, a plot, a monitor on another host): the publisher's subscription count
  exceeds the process's own subscriptions of the topic, looked at every :data:`CHECK_S`. From then
  on that topic goes through the middleware alone, for the rest of the session, as without this
  module (so no message is delivered twice and none is lost in a switch back);
- every subscription stays a subscription of the ROS graph: ``ros2 node info`` lists it, a
  publisher outside the process still reaches it, and the recorder's "every topic matched" counts
  hold;
- a publication from another thread than the spin loop's (a backend's receiving thread) goes
  through the middleware, which wakes the executor; a queued callback would wait for the loop.

What a process-wide delivery does not give: the middleware's history of a transient-local
publisher keeps only what went through it, so a subscriber outside the process that joins late
does not get the commands delivered within it (the reference preview and the latched topics are
not wired and keep theirs).
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from rclpy.node import Node
from rclpy.serialization import deserialize_message, serialize_message

from pneumatic_arc.control import registry

WIRED = ('/rig/sample', '/rig/truth', '/clock', '/estimator/pressures', '/valve_a/command', '/valve_b/command',
         *registry.state_topics())
"""The per-period topics (as the nodes of a session name them, resolved): handed over in the process."""
CHECK_S = 0.1
"""How often a publisher looks for a subscriber outside the process [s]."""
BUDGET = 16
"""Queued callbacks :meth:`IntraProcess.drain` runs before the executor gets a turn (a period has six)."""


@dataclass
class _Topic:
    """One wired topic: the process's subscriptions of it and whether it went outside."""

    name: str
    callbacks: list[tuple[Callable[[Any], None], bool]] = field(default_factory=list)
    """(callback, raw) of each callback subscription."""
    queues: list[deque[tuple[bytes, int]]] = field(default_factory=list)
    """The queue of each taken subscription: CDR bytes and the wall-clock time of delivery [ns]."""
    outside: bool = False
    """A subscriber outside the process was seen: the middleware carries this topic from now on."""

    @property
    def local_subscriptions(self) -> int:
        return len(self.callbacks) + len(self.queues)


class IntraProcess:
    """The intra-process deliveries of one process (see the module docstring)."""

    def __init__(self) -> None:
        self.topics: dict[str, _Topic] = {}
        self.pending: deque[tuple[Callable[[Any], None], Any]] = deque()
        """Queued callbacks with their message, oldest first."""
        self.delivered = 0
        """Messages handed over in the process (each subscription counts)."""
        self._thread = threading.get_ident()

    @classmethod
    def wire(cls, nodes: Sequence[Node]) -> IntraProcess:
        """Wire the WIRED topics that a node of ``nodes`` publishes and another subscribes; the
        subscriptions are served in the order of ``nodes`` (put the recorder last)."""
        self = cls()
        publishers = [pub for node in nodes for pub in node.publishers if pub.topic_name in WIRED]
        published = {pub.topic_name for pub in publishers}
        for node in nodes:
            for sub in node.subscriptions:
                if sub.topic_name in published:
                    self._topic(sub.topic_name).callbacks.append((sub.callback, sub.raw))
            for sub in getattr(node, 'taken_subscriptions', ()):
                if sub.topic_name in published:
                    queue: deque[tuple[bytes, int]] = deque(maxlen=max(1, sub.qos_profile.depth))
                    setattr(sub, 'intra_process_queue', queue)  # noqa: B010 (read by take_raw_received)
                    self._topic(sub.topic_name).queues.append(queue)
        for pub in publishers:
            if pub.topic_name in self.topics:
                setattr(pub, 'publish', self._publisher(pub, self.topics[pub.topic_name]))  # noqa: B010
        return self

    def _topic(self, name: str) -> _Topic:
        return self.topics.setdefault(name, _Topic(name))

    def _publisher(self, pub: Any, topic: _Topic) -> Callable[[Any], None]:
        """``pub.publish`` for a wired topic."""
        through_middleware = type(pub).publish.__get__(pub)
        msg_type = pub.msg_type
        look_at = [0.0]
        pending = self.pending

        def publish(msg: Any) -> None:
            if not topic.outside:
                now = time.monotonic()
                if now >= look_at[0]:
                    look_at[0] = now + CHECK_S
                    topic.outside = pub.get_subscription_count() > topic.local_subscriptions
            if topic.outside or threading.get_ident() != self._thread:
                through_middleware(msg)
                return
            raw = msg if isinstance(msg, bytes) else None
            if topic.queues:
                raw = raw if raw is not None else serialize_message(msg)
                received_ns = time.time_ns()  # as the middleware stamps what it receives
                for queue in topic.queues:
                    queue.append((raw, received_ns))
            for callback, wants_raw in topic.callbacks:
                if wants_raw:
                    raw = raw if raw is not None else serialize_message(msg)
                    pending.append((callback, raw))
                else:
                    as_object = msg if not isinstance(msg, bytes) else deserialize_message(msg, msg_type)
                    pending.append((callback, as_object))
            self.delivered += topic.local_subscriptions

        return publish

    def report(self) -> dict[str, Any]:
        """For the session's statistics: how each wired topic went, and the messages handed over."""
        ways = {name: 'middleware' if t.outside else 'in process' for name, t in sorted(self.topics.items())}
        return {'delivered': self.delivered, 'topics': ways}

    def drain(self, budget: int = BUDGET) -> None:
        """Run queued callbacks, those they queue too, up to ``budget`` of them (0: until none is left)."""
        pending = self.pending
        done = 0
        while pending and (budget <= 0 or done < budget):
            callback, msg = pending.popleft()
            callback(msg)
            done += 1

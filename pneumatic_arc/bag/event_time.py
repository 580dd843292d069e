"""Session time for the messages a node sends on its own schedule: ``/parameter_events``.

Bag time in this project is session time, the header stamp of the period's messages (period k at
k T from 0). A ParameterEvent (rcl_interfaces) is published when a set is done, between two of its
node's callbacks, so the recorder places it at the period the change first acts on: the period of
the first message that node published after the event. Both sides are compared on the time the
middleware stamped when each was published (``source_timestamp``: the wall clock of the node's
host), not on the event's own stamp (its node's clock: session time under ``use_sim_time``, which
moves in steps of the /clock rate), so the order holds across hosts and whatever clock the node
keeps. The event itself is written as it came.

- A node that publishes one of :data:`~pneumatic_arc.bag.topics.TIMING_TOPICS` (bridge, Kalman,
  each valve's controller): its first message there published after the event; an event that
  arrives before that message (the usual case) waits for it.
- A node that publishes none (``ros2 param`` itself, the trajectory node, the recorder): the
  newest period the recorder had when the event arrived.
- At close, an event still waiting goes one period after its node's last message.
"""

from __future__ import annotations

import struct
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

HISTORY = 4096
"""Period messages remembered per topic (4 s at 1 kHz): how late an event may arrive and still be placed."""


def event_origin(cdr: bytes) -> tuple[int, str]:
    """(stamp [ns], fully qualified node name) of a serialized ParameterEvent.

    After the 4-byte encapsulation header: builtin_interfaces/Time (int32 sec, uint32 nanosec),
    then the string ``node`` (uint32 length counting its terminating NUL, then the characters).
    """
    sec, nanosec, length = struct.unpack_from('<iII', cdr, 4)
    return sec * 1_000_000_000 + nanosec, bytes(cdr[16:16 + max(0, length - 1)]).decode(errors='replace')


@dataclass(frozen=True)
class _Waiting:
    """An event whose node has not yet published after it."""

    published_ns: int
    topics: tuple[str, ...]
    data: bytes


class EventTimes:
    """Places a session's node-stamped events at session time (module docstring).

    ``sent`` takes every period message of the timing topics as it is recorded (once per stamp),
    ``arrived`` every event; both return the events placed by that call as (bag time [ns], bytes).
    """

    def __init__(self, period_ns: int, *, history: int = HISTORY) -> None:
        self.period_ns = period_ns
        self.history = history
        self._sent: dict[str, deque[tuple[int, int]]] = {}
        """Per topic: (source_timestamp, header stamp) of the latest messages, oldest first."""
        self._waiting: list[_Waiting] = []
        self.newest_ns = 0
        """The newest period stamp recorded on a timing topic."""

    def sent(self, topic: str, stamp_ns: int, source_ns: int) -> list[tuple[int, bytes]]:
        """A period message of ``topic`` stamped ``stamp_ns``, published at ``source_ns`` (its node's clock)."""
        sent = self._sent.get(topic)
        if sent is None:
            sent = self._sent[topic] = deque(maxlen=self.history)
        sent.append((source_ns, stamp_ns))
        self.newest_ns = max(self.newest_ns, stamp_ns)
        if not self._waiting:
            return []
        placed = [(stamp_ns, w.data) for w in self._waiting if topic in w.topics and source_ns > w.published_ns]
        if placed:
            self._waiting = [w for w in self._waiting if not (topic in w.topics and source_ns > w.published_ns)]
        return placed

    def _first_after(self, published_ns: int, topics: Sequence[str]) -> int | None:
        """The stamp of the earliest remembered message on ``topics`` published after ``published_ns``."""
        first: int | None = None
        for topic in topics:
            for source_ns, stamp_ns in reversed(self._sent.get(topic, ())):
                if source_ns <= published_ns:
                    break
                first = stamp_ns if first is None else min(first, stamp_ns)
        return first

    def arrived(self, data: bytes, topics: Sequence[str], source_ns: int) -> list[tuple[int, bytes]]:
        """An event published at ``source_ns`` (its middleware's ``source_timestamp``) by a node that
        publishes ``topics`` of the timing topics (none: it publishes none)."""
        if not topics:
            return [(self.newest_ns, data)]
        first = self._first_after(source_ns, topics)
        if first is not None:
            return [(first, data)]
        self._waiting.append(_Waiting(source_ns, tuple(topics), data))
        return []

    def close(self) -> list[tuple[int, bytes]]:
        """The events still waiting, one period after their node's last message (the session ended first)."""
        placed = []
        for w in self._waiting:
            last = max((sent[-1][1] for t in w.topics if (sent := self._sent.get(t))), default=None)
            placed.append((self.newest_ns if last is None else last + self.period_ns, w.data))
        self._waiting = []
        return placed

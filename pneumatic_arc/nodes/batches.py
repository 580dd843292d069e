"""Per-period streams that only a recorder or a plot reads, sent POINTS periods to a message.

On this machine a message costs each process it reaches about 50 µs whatever its size, and its
publisher about as much (``make bench``, "what a message costs"): the simulator's truth and the
controllers' state, one message a period each, cost the graph more than the physics. They are
batched (RigTruth, ArcState, PidState: docs/graph.md); the control chain's own messages are not.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

from pneumatic_arc.cdr import Codec, batch_points, msg_fields


class PointBatch:
    """Collects one point a period and sends them as one batched message.

    ``add(stamp_ns, values)`` takes a point's values in the order of the message's array fields
    (an array field of ``w`` values a point takes ``w`` of them: ArcState's C_q takes three). A
    batch goes out when POINTS are in, before a point that does not follow the last by one period
    (the bridge skipped periods, a restart), with the point stamped ``last_ns`` (the session's last
    step, when known) and on :meth:`flush` (close).
    """

    def __init__(self, name: str, period_ns: int, send: Callable[[bytes], None], *,
                 last_ns: int | None = None) -> None:
        msgtype = f'pneumatic_arc_msgs/msg/{name}'
        points, fields = batch_points(msgtype), msg_fields(msgtype)
        if points is None or fields is None or [n for _, n in fields[:2]] != ['period_ns', 'count']:
            msg = f'{name} is not a batched pneumatic_arc_msgs type (period_ns, count, then arrays of POINTS).'
            raise ValueError(msg)
        self.codec = Codec(name)
        self.points = points
        self.period_ns = period_ns
        self.last_ns = last_ns
        self.send = send
        self.widths = [int(t.partition('[')[2].rstrip(']')) // points for t, _ in fields[2:]]
        """Values a point holds in each array field."""
        self._size = sum(self.widths)
        self.first_ns = 0
        self.rows: list[Sequence[float | bool]] = []

    def add(self, stamp_ns: int, values: Sequence[float | bool]) -> None:
        """One period's point; sends the batch when it is full."""
        if len(values) != self._size:
            msg = f'{self.codec.view.__name__}: a point holds {self._size} values, not {len(values)}.'
            raise ValueError(msg)
        if self.rows and stamp_ns != self.first_ns + len(self.rows) * self.period_ns:
            self.flush()
        if not self.rows:
            self.first_ns = stamp_ns
        self.rows.append(values)
        if len(self.rows) == self.points or (self.last_ns is not None and stamp_ns >= self.last_ns):
            self.flush()

    def flush(self) -> None:
        """Send the points held (if any) as one message."""
        rows, count = self.rows, len(self.rows)
        if not count:
            return
        self.rows = []
        packed: list[float | bool | int] = [self.period_ns, count]
        start = 0
        for width in self.widths:
            for i in range(self.points):
                row = rows[i] if i < count else None
                packed.extend(row[start:start + width] if row is not None else [0] * width)
            start += width
        self.send(self.codec.pack(self.first_ns, *packed))

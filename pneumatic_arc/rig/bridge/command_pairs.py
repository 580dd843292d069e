"""Both valves' commands answering one sample, paired by the sample's index.

The bridge publishes sample k and gets two commands back, valve A's (the trajectory node) and
valve B's (the controller), each stamped with sample k's time. A pair goes to the rig once both
are in; a command for a sample already answered (a re-sent lockstep step, a late duplicate) is
dropped, and once sample k is paired every unpaired command older than k is too: the rig never
gets an old half. The latency of a sample is its publication to valve B's command, on the wall
clock, as the middleware stamps what it receives (``received_timestamp``).
"""

from __future__ import annotations

from pneumatic_arc.realtime import LatencyHistogram

KEEP_PUBLISHED = 100
"""Publication times kept for samples this many indices behind the newest (older ones never answer)."""


class CommandPairs:
    """Pairs valve A's and valve B's command by sample index; times sample -> valve B command."""

    def __init__(self) -> None:
        self.pending: dict[str, dict[int, float]] = {'a': {}, 'b': {}}
        self.answered = -1
        """The newest sample index answered (by a pair, or by the safe state: :meth:`answer`)."""
        self.latencies = LatencyHistogram()
        self._published_ns: dict[int, int] = {}

    def published(self, index: int, wall_ns: int) -> None:
        """Sample ``index`` went out at ``wall_ns`` (wall clock [ns since the epoch])."""
        self._published_ns[index] = wall_ns
        if len(self._published_ns) > 2 * KEEP_PUBLISHED:
            for old in [k for k in self._published_ns if k < index - KEEP_PUBLISHED]:
                del self._published_ns[old]

    def put(self, valve: str, index: int, voltage_v: float, received_ns: int) -> tuple[float, float] | None:
        """File valve ``valve``'s command for sample ``index``; (u_a, u_b) [V] once both are in, else None.

        The caller sends the pair and then calls :meth:`answer`; a command for a sample answered
        already returns None and changes nothing.
        """
        if index <= self.answered:
            return None
        self.pending[valve][index] = voltage_v
        if valve == 'b' and (sent := self._published_ns.pop(index, None)) is not None:
            self.latencies.add((received_ns - sent) * 1e-9)
        a, b = self.pending['a'], self.pending['b']
        if index not in a or index not in b:
            return None
        pair = a.pop(index), b.pop(index)
        for half in (a, b):
            for old in [k for k in half if k < index]:
                del half[old]
        return pair

    def answer(self, index: int) -> None:
        """Sample ``index`` is answered (a pair or the safe state went to the rig)."""
        self.answered = max(self.answered, index)

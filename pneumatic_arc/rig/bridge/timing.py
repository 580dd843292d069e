"""Where a rig's period goes inside the bridge, measured stage by stage.

The rig's own statistics give the whole loop (its sample sent, the command answering it back);
these split the bridge's part of it, each stage a :class:`~pneumatic_arc.realtime.LatencyHistogram`
(monotonic clock of the bridge's process):

- ``arrival_to_receipt``: the sample's datagram at the host (the kernel's timestamp) -> the
  bridge's loop has it (its wake-up, or the work it was still doing: the executor's callbacks);
- ``receipt_to_publication``: the sample's datagram received -> ``rig/sample`` published;
- ``publication_to_commands``: ``rig/sample`` published -> the second valve command answering that
  sample received (the graph: estimator, trajectory, controller and two middleware hops);
- ``commands_to_sent``: that command -> the command datagram sent to the rig.

What is left of the rig's figure is the link and the rig's own wake-ups.

The simulated rig in real time (``backend:=sim``) has its sample at its due time, the period's
deadline on the bridge's clock: ``receipt_to_publication`` is then the bridge's wake-up after the
deadline and its work up to ``rig/sample`` out, ``publication_to_commands`` runs to the next
deadline, where the bridge takes the commands that came (the graph's time is not in it), and
``commands_to_sent`` the simulator taking the pair. Every µs of the first is taken from the
graph's period: the commands answering that sample must be in by the next deadline.
"""

from __future__ import annotations

from pneumatic_arc.realtime import LatencyHistogram

STAGES = ('arrival_to_receipt', 'receipt_to_publication', 'publication_to_commands', 'commands_to_sent')


class BridgeTiming:
    """The four stages of one sample at a time (a newer sample replaces an unanswered one)."""

    def __init__(self) -> None:
        self.stages = {name: LatencyHistogram() for name in STAGES}
        self._index = -1
        self._received_s = self._published_s = self._commanded_s = 0.0

    def received(self, index: int, received_s: float, arrived_s: float | None = None) -> None:
        """Sample ``index`` came from the rig at ``received_s`` (at the host at ``arrived_s``, where known)."""
        self._index, self._received_s = index, received_s
        if arrived_s is not None:
            self.stages['arrival_to_receipt'].add(max(0.0, received_s - arrived_s))
        self._published_s = self._commanded_s = 0.0

    def published(self, now_s: float) -> None:
        """The newest sample is published."""
        if self._index >= 0 and not self._published_s:
            self._published_s = now_s
            self.stages['receipt_to_publication'].add(now_s - self._received_s)

    def commanded(self, index: int, now_s: float) -> None:
        """Both commands answering sample ``index`` are in."""
        if index == self._index and self._published_s and not self._commanded_s:
            self._commanded_s = now_s
            self.stages['publication_to_commands'].add(now_s - self._published_s)

    def sent(self, index: int, now_s: float) -> None:
        """The command datagram answering sample ``index`` is sent."""
        if index == self._index and self._commanded_s:
            self.stages['commands_to_sent'].add(now_s - self._commanded_s)
            self._index = -1

    def as_dict(self) -> dict[str, dict[str, float | None]] | None:
        """p50 and p99 [ms] of each stage; None before any sample was timed."""
        if not self.stages['receipt_to_publication'].total:
            return None
        return {name: {'p50_ms': h.percentile_ms(50.0), 'p99_ms': h.percentile_ms(99.0)}
                for name, h in self.stages.items() if h.total}

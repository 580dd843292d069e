"""How a bag was made, from its custom data: timing mode, process layout, real-time set-up, timing.

The recorder stores ``mode`` (lockstep | realtime, from the bridge's ``rig/info``), ``composed``
(every node in one process or not), ``realtime`` (what real-time set-up each process asked for and
got, from ``session/realtime``) and ``rig`` (the bridge's backend, the rig's identity and, at the
end, the session's statistics). Bags of older versions lack some: those fields are None.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from typing import Any

TIMING_KEYS = ('real_time_factor', 'missing_commands', 'safe_state_periods', 'overruns', 'latency_p50_ms',
               'latency_p99_ms', 'wall_time_s')
"""The bridge's statistics a comparison of bags needs beside the metrics."""


@dataclass(frozen=True)
class Provenance:
    """What the bag says about how its session ran."""

    mode: str | None
    composed: bool | None
    realtime: dict[str, Any] | None
    timing: dict[str, Any] | None

    def describe(self) -> str:
        """'lockstep, one process' / 'realtime, a process per node, SCHED_FIFO 20' ('' if unknown)."""
        parts = [self.mode] if self.mode else []
        if self.composed is not None:
            parts.append('one process' if self.composed else 'a process per node')
        fifo = sorted({f"{p.get('scheduler')} {p.get('priority')}" for p in (self.realtime or {}).values()
                       if p.get('priority')})
        parts += fifo
        return ', '.join(parts)

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def _json(text: str | None) -> Any:
    try:
        return json.loads(text) if text else None
    except ValueError:
        return None


def provenance(custom: dict[str, str]) -> Provenance:
    """The :class:`Provenance` of a bag's custom data."""
    rig = _json(custom.get('rig')) or {}
    stats = rig.get('statistics') or {}
    mode = custom.get('mode') or rig.get('mode') or stats.get('mode')
    composed = {'true': True, 'false': False}.get(custom.get('composed', ''))
    timing = {k: stats[k] for k in TIMING_KEYS if k in stats} or None
    return Provenance(mode, composed, _json(custom.get('realtime')), timing)


def mixed_modes(items: list[Provenance]) -> bool:
    """Whether a comparison mixes real-time and lockstep bags (unknown modes are left out)."""
    return len({p.mode for p in items if p.mode}) > 1

"""What the bridge counts of a rig's periods: for its statistics and for /diagnostics."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any


@dataclass
class PeriodCounts:
    """Periods without a fresh command, overruns, safe-state periods and lockstep re-sends."""

    period_ns: int
    missing: int = 0
    """Real time: periods at whose sample no new command had come since the last (the rig held the old)."""
    overruns: int = 0
    """Sample indices skipped: the rig ran late, or the link lost them."""
    safe_periods: int = 0
    """Periods the bridge answered with the safe state (stale commands, or deactivated)."""
    resends: int = 0
    """Samples published again because no answer came (lockstep, or before the rig's clock runs)."""
    missing_by_second: dict[int, int] = field(default_factory=dict)
    """Where the missing periods cluster: count by second of the session."""

    def sample(self, skipped: int) -> None:
        """A sample came, ``skipped`` indices after the one before it (0: on time; below 0: a repeat)."""
        self.overruns += max(skipped, 0)

    def missed(self, index: int, periods: int) -> None:
        """``periods`` periods up to sample ``index`` had no fresh command."""
        self.missing += periods
        second = index * self.period_ns // 1_000_000_000
        self.missing_by_second[second] = self.missing_by_second.get(second, 0) + periods

    def as_dict(self) -> dict[str, Any]:
        """The statistics' names for them (``missing_by_second`` keyed by the second as text)."""
        return {'missing_commands': self.missing,
                'missing_by_second': {str(k): v for k, v in sorted(self.missing_by_second.items())},
                'safe_state_periods': self.safe_periods, 'overruns': self.overruns, 'resends': self.resends}

"""The bridge's one line at the end of a session, read from its statistics.

The statistics themselves (every count, the latency histogram's percentiles, the link's and the
rig's figures) stay whole in the bridge's statistics file and in the last ``rig/info``; the log
gets what a person watching the session wants to see, with the figures rounded to what they mean.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any


def _ms(value: Any) -> str:
    return 'n/a' if value is None else f'{value:.2f} ms'


def finished_line(stats: Mapping[str, Any]) -> str:
    """``finished: N steps, MODE on BACKEND, ...`` from the bridge's statistics (``PlantNode._stats``)."""
    head = f"finished: {stats.get('steps', 0)} steps, {stats.get('mode', '?')} on {stats.get('backend', '?')}"
    wall, factor = stats.get('wall_time_s'), stats.get('real_time_factor')
    if wall is not None:
        head += f', {wall:.2f} s' + (f' ({factor:.2f}x real time)' if factor is not None else '')
    parts = [head]
    if stats.get('latency_p50_ms') is not None:
        parts.append(f"latency p50 {_ms(stats['latency_p50_ms'])}, p99 {_ms(stats.get('latency_p99_ms'))}")
    parts.append(f"{stats.get('missing_commands', 0)} periods without a fresh command, "
                 f"{stats.get('overruns', 0)} overruns, {stats.get('safe_state_periods', 0)} safe-state periods, "
                 f"over-pressure periods A {stats.get('overpressure_periods_a', 0)} / B "
                 f"{stats.get('overpressure_periods', 0)}, {stats.get('end_position_periods', 0)} periods past an end "
                 f"position, {stats.get('resends', 0)} re-sends")
    if stats.get('failure'):
        parts.append(f"failure: {stats['failure']}")
    return '; '.join(parts)

"""What every command pair passes on its way to the rig: the position guard, then each chamber's interlock.

One :class:`Guards` per bridge holds the position guard at the software end positions
(:mod:`~pneumatic_arc.rig.bridge.position_guard`) and the over-pressure interlock of chamber A and of
chamber B (:mod:`~pneumatic_arc.rig.bridge.interlock`, one instance each). They act on the newest
sample's measured position and pressures. The interlocks come last: over-pressure vents a chamber
whatever the carriage's position. The safe state skips the position guard (the closed centre drives
nothing) but not the interlocks. Every backend's commands pass here, in lockstep and in real time.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from pneumatic_arc.rig.bridge.interlock import Interlock
from pneumatic_arc.rig.bridge.position_guard import PositionGuard, end_positions
from pneumatic_arc.rig.link.protocol import (
    STATUS_END_POSITION,
    STATUS_INTERLOCK,
    STATUS_INTERLOCK_A,
    STATUS_VENTING,
    STATUS_VENTING_A,
)

if TYPE_CHECKING:
    from pneumatic_arc.experiment.scenario import Scenario
    from pneumatic_arc.rig.bridge.backend import Reading
    from pneumatic_arc.rig.bridge.params import BridgeParams


class Guards:
    """The position guard and both chambers' interlocks; ``log(level, text)`` gets one line per episode.

    Each line names the session time of the sample it judged (its bag time, k times the period): the
    log's own stamps are the wall clock, as every ROS log line's are, in lockstep and real time alike.
    """

    def __init__(self, params: BridgeParams, scenario: Scenario, log: Callable[[str, str], None]) -> None:
        margin = params.overpressure_margin_pa
        self.a = Interlock(params.max_pressure_a_pa, margin, interlock_bit=STATUS_INTERLOCK_A,
                           venting_bit=STATUS_VENTING_A, chamber='A')
        self.b = Interlock(params.max_pressure_b_pa, margin, interlock_bit=STATUS_INTERLOCK,
                           venting_bit=STATUS_VENTING, chamber='B')
        self.position = PositionGuard(*end_positions(params.position_guard, params.stroke_margin_m,
                                                     scenario.motion_spec, stroke_m=scenario.plant.stroke_m,
                                                     initial_position_m=scenario.plant.initial_position_m),
                                      bit=STATUS_END_POSITION)
        self.log = log
        self.measured = (0.0, 0.0, scenario.plant.initial_position_m)
        """(p_a [Pa], p_b [Pa], x [m]) of the newest sample."""
        self.period_s = scenario.period_s
        self.measured_at_s = 0.0
        """The newest sample's session time [s]."""
        self._reported = (0, 0)

    def measure(self, r: Reading) -> None:
        """The newest sample's readings, which the next command pair is judged by."""
        self.measured = (r.pressure_a_pa, r.pressure_b_pa, r.position_m)
        self.measured_at_s = r.index * self.period_s

    def apply(self, u_a: float, u_b: float, *, safe: bool = False) -> tuple[float, float, int, bool]:
        """(valve A's, valve B's command [V], the status bits set, True when a venting episode began now)."""
        p_a, p_b, x = self.measured
        bits = 0
        if not safe and self.position.armed:
            u_a, u_b, bits, side = self.position.apply(x, u_a, u_b)
            if side:
                end = self.position.ends[side > 0]
                self.log('warning', f'at {self.measured_at_s:.3f} s (session time) the carriage at {x:.6g} m is '
                                    f'past the {"upper" if side > 0 else "lower"} end position {end:g} m: commands '
                                    'driving it further out are held at the closed centre')
        u_a, bits_a, began_a = self._interlock(self.a, p_a, u_a)
        u_b, bits_b, began_b = self._interlock(self.b, p_b, u_b)
        return u_a, u_b, bits | bits_a | bits_b, began_a or began_b

    def _interlock(self, lock: Interlock, measured_pa: float, command_v: float) -> tuple[float, int, bool]:
        command_v, bits, began = lock.apply(measured_pa, command_v)
        if began:
            self.log('error', f'at {self.measured_at_s:.3f} s (session time) chamber {lock.chamber} at '
                              f'{measured_pa:.0f} Pa, above max_pressure_{lock.chamber.lower()}_pa: venting')
        return command_v, bits, began

    def health(self) -> tuple[int, str] | None:
        """An ERROR while a chamber vents or when it vented since the last report; a WARN while the carriage is
        past an end position; None: nothing to say."""
        reported, self._reported = self._reported, (self.a.episodes, self.b.episodes)
        # latched until reported: a venting episode shorter than the report period is still an ERROR
        venting = [f'chamber {lock.chamber} over-pressure: venting ({lock.episodes} episodes so far)'
                   for lock, before in zip((self.a, self.b), reported, strict=True)
                   if lock.venting or lock.episodes > before]
        if venting:
            return 2, '; '.join(venting)
        if self.position.side:
            return 1, (f'the carriage past the {"upper" if self.position.side > 0 else "lower"} end position: '
                       f'commands driving it further out held ({self.position.episodes} episodes so far)')
        return None

    def counts(self) -> dict[str, Any]:
        """The statistics' names: per chamber and for the position guard; ``overpressure_periods`` and
        ``vent_episodes`` stay chamber B's."""
        return {'overpressure_periods': self.b.periods, 'vent_episodes': self.b.episodes,
                'overpressure_periods_a': self.a.periods, 'vent_episodes_a': self.a.episodes,
                'overpressure_periods_b': self.b.periods, 'vent_episodes_b': self.b.episodes,
                'end_position_periods': self.position.periods, 'end_position_episodes': self.position.episodes}

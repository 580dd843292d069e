"""The bridge's guard at the software end positions: no command drives the carriage further out, ROS-free.

The carriage's force balance (:func:`plant_sim.rig_model.derivative`) is

.. math:: m \\ddot x = (p_a - p_b) A - F_f + F_{stop}

with x growing toward chamber B. Above the closed centre a valve charges its chamber, below it vents
it (:func:`plant_sim.valve.path_areas`, the same on either side). So valve A above the centre and
valve B below it push the carriage toward +x (chamber B's end); valve A below and valve B above push
it toward -x (chamber A's end).

With the measured position past the upper end position, each valve's half that pushes toward +x is
held at the closed centre (valve A's command at most, valve B's at least the centre); past the lower
end, each half that pushes toward -x. The other halves pass, so the controller can always bring the
carriage back, and the pressures a held valve had stay where they are (the closed centre shuts both
paths). The guard holds only while the carriage is past the end; an episode (one log line, one count)
lasts until it is back inside by ``release_m``, so a carriage resting on the end position with the
sensor's noise around it is one episode, not one a period.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from plant_sim.param_spec import ParameterError
from pneumatic_arc.rig.link.limits import VALVE_CLOSED_CENTRE_V

GUARD_RELEASE_M = 1e-3
"""An end-position episode ends once the carriage is back inside the end position by this much [m]."""


class PositionGuard:
    """Holds the commands that drive the carriage past ``lower_m`` or ``upper_m`` (either may be infinite: none)."""

    def __init__(self, lower_m: float, upper_m: float, *, bit: int, release_m: float = GUARD_RELEASE_M) -> None:
        self.ends = (lower_m, upper_m)
        self.bit = bit
        self.release_m = release_m
        self.side = 0
        """-1: an episode at the lower end, +1: at the upper end, 0: none."""
        self.periods = 0
        """Periods the carriage was measured past an end position (the guard engaged)."""
        self.episodes = 0
        """Times the carriage passed an end position (from inside, by the release distance)."""

    @property
    def armed(self) -> bool:
        """Whether there is an end position to guard."""
        return math.isfinite(self.ends[0]) or math.isfinite(self.ends[1])

    def apply(self, position_m: float, command_a_v: float, command_b_v: float) -> tuple[float, float, int, int]:
        """(valve A's, valve B's command [V], the status bit it set, the side of an episode that begins now: -1
        lower, +1 upper, 0 none)."""
        lower, upper = self.ends
        past = 1 if position_m > upper else -1 if position_m < lower else 0
        began = 0
        if past and past != self.side:
            began = self.side = past
            self.episodes += 1
        elif ((self.side > 0 and position_m < upper - self.release_m)
              or (self.side < 0 and position_m > lower + self.release_m)):
            self.side = 0
        if not past:
            return command_a_v, command_b_v, 0, began
        self.periods += 1
        centre = VALVE_CLOSED_CENTRE_V
        if past > 0:  # toward +x: valve A charging, valve B venting
            return min(command_a_v, centre), max(command_b_v, centre), self.bit, began
        return max(command_a_v, centre), min(command_b_v, centre), self.bit, began


def end_positions(guard: str, stroke_margin_m: float, motion_spec: Mapping[str, Any], *, stroke_m: float,
                  initial_position_m: float) -> tuple[float, float]:
    """(lower, upper) end position [m] the guard keeps (``position_guard``, docs/graph.md): ``scenario``, the
    motion section's ``min_position_m`` / ``max_position_m`` (an end it does not set is not guarded: an open
    loop that rests on an end stop, as ``step_moving`` does, is left alone); ``stroke``, where it sets none,
    the stroke's end ``stroke_margin_m`` inside; ``off``, none. Raises ParameterError for a stroke guard that
    leaves no stroke or the carriage's start outside it."""
    if guard == 'off':
        return -math.inf, math.inf
    default = (stroke_margin_m, stroke_m - stroke_margin_m) if guard == 'stroke' else (-math.inf, math.inf)
    lower = float(motion_spec.get('min_position_m', default[0]))
    upper = float(motion_spec.get('max_position_m', default[1]))
    if not lower <= initial_position_m <= upper:
        msg = (f'plant_node: position_guard {guard} keeps the carriage within {lower:g} .. {upper:g} m '
               f'(stroke_margin_m = {stroke_margin_m:g} m inside the stroke where the scenario sets no end), but it '
               f"starts at {initial_position_m:g} m: start it inside them, or set the ends in the motion section "
               '(min_position_m, max_position_m).')
        raise ParameterError(msg)
    return lower, upper

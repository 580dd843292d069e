"""The bridge's over-pressure interlock on one chamber: the same rule for chamber A and chamber B, ROS-free.

Each chamber has its own instance, acting on that chamber's measured pressure and on the command of
the valve that feeds it (valve A charges chamber A above the closed centre, valve B chamber B: the
same 5/3 valve on either side, :func:`plant_sim.valve.path_areas`), before a command goes to the rig:

- within ``margin_pa`` below ``max_pa``, the valve may no longer charge: a command above the closed
  centre is held there (the chamber's ``interlock`` status bit);
- above ``max_pa`` it vents (0 V, the chamber's ``venting`` bit) until the pressure is
  ``VENT_RELEASE_PA`` below the limit. The margin covers what the tube and the spool still deliver.
"""

from __future__ import annotations

from pneumatic_arc.rig.link.limits import VALVE_CLOSED_CENTRE_V

VENT_RELEASE_PA = 20e3
"""The venting interlock releases this far below the limit [Pa]."""


class Interlock:
    """One chamber's over-pressure limit; counts what it did."""

    def __init__(self, max_pa: float, margin_pa: float, *, interlock_bit: int, venting_bit: int,
                 chamber: str = 'B') -> None:
        self.max_pa = max_pa
        self.margin_pa = margin_pa
        self.bits = (interlock_bit, venting_bit)
        self.chamber = chamber
        """'A' or 'B': the chamber it guards, as the log line and /diagnostics name it."""
        self.venting = False
        self.periods = 0
        """Commands held at the closed centre or vented."""
        self.episodes = 0
        """Times venting began."""

    def apply(self, measured_pa: float, command_v: float) -> tuple[float, int, bool]:
        """(the valve's command [V], the status bits it set, True when a venting episode begins now)."""
        began = False
        if measured_pa > self.max_pa:
            began = not self.venting
            self.episodes += began
            self.venting = True
        elif measured_pa < self.max_pa - VENT_RELEASE_PA:
            self.venting = False
        if self.venting:
            self.periods += 1
            return 0.0, self.bits[1], began
        if measured_pa > self.max_pa - self.margin_pa and command_v > VALVE_CLOSED_CENTRE_V:
            self.periods += 1
            return VALVE_CLOSED_CENTRE_V, self.bits[0], False
        return command_v, 0, False

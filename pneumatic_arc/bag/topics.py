"""Every topic of the graph: its message type and how it is delivered (DESIGN.md, "Node graph")."""

from __future__ import annotations

from typing import Final

FLUID = 'sensor_msgs/msg/FluidPressure'
CYLINDER = 'pneumatic_arc_msgs/msg/CylinderState'
ESTIMATE = 'pneumatic_arc_msgs/msg/PressureEstimate'
REFERENCE = 'pneumatic_arc_msgs/msg/PressureReference'
VALVE = 'pneumatic_arc_msgs/msg/ValveCommand'

TOPICS: Final[dict[str, str]] = {
    '/chamber_a/pressure': FLUID,
    '/chamber_b/pressure': FLUID,
    '/supply/pressure': FLUID,
    '/chamber_b/pressure_true': FLUID,
    '/cylinder/state': CYLINDER,
    '/cylinder/state_true': CYLINDER,
    '/chamber_b/pressure_estimate': ESTIMATE,
    '/supply/pressure_estimate': ESTIMATE,
    '/chamber_b/pressure_reference': REFERENCE,
    '/cylinder/position_reference': CYLINDER,
    '/valve_a/command': VALVE,
    '/valve_b/command': VALVE,
    '/arc/state': 'pneumatic_arc_msgs/msg/ArcState',
    '/pid/state': 'pneumatic_arc_msgs/msg/PidState',
}
"""Recorded topics. ``/clock`` is published in sim time but not recorded (the stamps carry it)."""

CUSTOM_TYPES: Final[tuple[str, ...]] = ('CylinderState', 'PressureEstimate', 'PressureReference', 'ValveCommand',
                                        'ArcState', 'PidState')

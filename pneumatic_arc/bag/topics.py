"""Every topic of the graph and its message type (DESIGN.md, "Node graph"; docs/graph.md).

Per control period the graph carries one rig/sample, one estimator/pressures and one command per
valve; the simulator's truth (rig/truth) and the controller's state go ten periods to a message
(pneumatic_arc/nodes/batches.py), and the reference goes ahead as reference/preview a few times a
second. Beside them the recorder keeps ``/parameter_events``, what every node says of its
parameters, at the session time each event arrived in (:mod:`pneumatic_arc.bag.event_time`).
"""

from __future__ import annotations

from typing import Final

from pneumatic_arc.control import registry

SAMPLE = 'pneumatic_arc_msgs/msg/RigSample'
TRUTH = 'pneumatic_arc_msgs/msg/RigTruth'
ESTIMATES = 'pneumatic_arc_msgs/msg/PressureEstimates'
PREVIEW = 'pneumatic_arc_msgs/msg/ReferencePreview'
VALVE = 'pneumatic_arc_msgs/msg/ValveCommand'

TOPICS: Final[dict[str, str]] = {
    '/rig/sample': SAMPLE,
    '/rig/truth': TRUTH,
    '/estimator/pressures': ESTIMATES,
    '/reference/preview': PREVIEW,
    '/valve_a/command': VALVE,
    '/valve_b/command': VALVE,
    **registry.state_topics(),
}
"""Recorded topics: the graph's, and every controller's state (:mod:`pneumatic_arc.control.registry`).
``/clock`` is published in sim time but not recorded (the stamps carry it)."""

PARAMETER_EVENTS = '/parameter_events'
EVENT_TOPICS: Final[dict[str, str]] = {PARAMETER_EVENTS: 'rcl_interfaces/msg/ParameterEvent'}
"""Recorded too, but stamped by a node's own clock: their bag time is the session time they arrived in."""

TIMING_TOPICS: Final[tuple[str, ...]] = ('/rig/sample', '/estimator/pressures', '/valve_b/command',
                                         '/valve_a/command')
"""One message a period each, from one node each (bridge, Kalman, each valve's controller): what places
that node's parameter events on the session's time axis (:mod:`pneumatic_arc.bag.event_time`)."""

CUSTOM_TYPES: Final[tuple[str, ...]] = ('RigSample', 'RigTruth', 'ChannelEstimate', 'PressureEstimates',
                                        'ReferencePreview', 'ValveCommand',
                                        *(s.state_type for s in registry.REGISTRY.values() if s.state_type))
"""pneumatic_arc_msgs types, in an order where each type's members come before it."""

"""The graph's QoS: one profile per kind of stream, and the read-only parameters that choose them.

Lockstep needs every sample: by default the sensor streams are reliable with a deep queue, which a
best-effort subscriber (a plotting tool, a rig-side monitor) still accepts. In real time a late
sample is worthless, so sessions there set every node's ``sensor_qos`` and ``command_qos`` to
best_effort.
"""

from __future__ import annotations

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from pneumatic_arc.nodes.parameters import declare

# Lockstep needs every sample: by default the sensor streams are reliable with a deep queue, which a
# best-effort subscriber (a plotting tool, a rig-side monitor) still accepts. In real time a late
# sample is worthless, so sessions there set every node's ``sensor_qos`` to best_effort.
SENSOR_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
READY_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL)
"""The recorder's one-off 'every topic matched' signal, kept for late subscribers."""
BEST_EFFORT_SENSOR_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT,
                                    history=HistoryPolicy.KEEP_LAST)
"""Real time: a node of the control chain that falls behind sees only the newest sample, never a
backlog of stale ones (a command computed from a sample 100 ms old is worse than none)."""
RECORDER_BEST_EFFORT_QOS = QoSProfile(depth=200, reliability=ReliabilityPolicy.BEST_EFFORT,
                                      history=HistoryPolicy.KEEP_LAST)
"""Real time, the recorder: it may fall behind for a moment and catch up; it keeps what it can."""
REALTIME_TOPIC = 'session/realtime'
"""Latched, one message per process: the real-time set-up it asked for and got (RealtimeReport)."""
REALTIME_QOS = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL)
"""A subscriber of ``session/realtime``: the latched message of every process of a session."""
"""The per-period messages' CDR codecs (the controllers' states have theirs in their nodes)."""
SENSOR_TOPICS = ('rig/sample', 'rig/truth', 'estimator/pressures', '/clock')
"""The sensor streams (and their estimates): their QoS follows ``sensor_qos``."""
COMMAND_TOPICS = ('valve_a/command', 'valve_b/command')
"""The valve commands: their QoS follows ``command_qos``; states and references are always reliable."""
PREVIEW_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
"""The reference preview: a few messages a second, kept for a controller that joins late."""
COMMAND_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
"""Valve commands with ``command_qos`` reliable (lockstep), published and recorded: a subscriber that
matches a publisher late (the recorder, when a controller was restarted and its new process answers at
once) still gets the last thousand. A volatile publisher (``ros2 topic pub``) reaches the bridge but not
the recorder."""
STATE_QOS = COMMAND_QOS
"""The controllers' states (ten periods a message): the same, reliable and transient local, in every mode."""
COMMAND_IN_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
"""The bridge's valve-command subscription: volatile, a command is for its own period, never replayed."""
BEST_EFFORT_COMMAND_QOS = RECORDER_BEST_EFFORT_QOS
"""Real time (``command_qos`` best_effort), the controllers' publishers and the recorder: a reliable writer
costs its process a heartbeat and its DDS event thread a wake-up on every message, and the readers
acknowledgements; a command that is late at the rig's deadline is worthless, and the bridge applies the
newest there anyway (docs/explanation/realtime.md)."""


def _reliable(node: Node, name: str, streams: str) -> bool:
    """The read-only parameter ``name`` (reliable | best_effort) of a kind of stream: True for reliable."""
    choice = declare(node, name, 'reliable', f'{streams}: reliable (lockstep) | best_effort (real time)')
    if choice not in ('reliable', 'best_effort'):
        msg = f"{node.get_name()}: {name} must be 'reliable' or 'best_effort', not {choice!r}."
        raise ValueError(msg)
    return bool(choice == 'reliable')


def sensor_qos(node: Node, *, recorder: bool = False) -> QoSProfile:
    """The QoS of this node's sensor streams, from its read-only parameter ``sensor_qos``."""
    if _reliable(node, 'sensor_qos', 'sensor streams'):
        return SENSOR_QOS
    return RECORDER_BEST_EFFORT_QOS if recorder else BEST_EFFORT_SENSOR_QOS


def command_qos(node: Node, *, bridge: bool = False) -> QoSProfile:
    """The QoS of this node's valve-command publishers or subscriptions, from its read-only parameter
    ``command_qos``: ``reliable`` (lockstep: every command, transient local for the recorder) or
    ``best_effort`` (real time). A best-effort bridge hears a reliable publisher too, never the reverse
    (rclpy then warns of incompatible QoS): the session sets every node alike."""
    if _reliable(node, 'command_qos', 'valve commands'):
        return COMMAND_IN_QOS if bridge else COMMAND_QOS
    return BEST_EFFORT_SENSOR_QOS if bridge else BEST_EFFORT_COMMAND_QOS



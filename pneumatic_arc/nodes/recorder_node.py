"""recorder_node: every topic of the graph into one MCAP bag (rosbag2 version 9) with rosbags.

Raw subscriptions hand over the CDR bytes; each (topic, stamp) is written once (a re-sent
lockstep step is not recorded twice), bag time is the header stamp. The bag's custom data holds
the scenario, the parameter files, the package version, the git revision and, under ``rig``, what
the bridge says of its rig (``rig/info``: backend, mode, the target's identity and limits, and at
the end the bridge's and the link's statistics). With a known
number of steps the recorder finishes by itself once the last valve B command is in.

The recorder wakes once a period, not once a message: only valve A's command and the low-rate
topics have callbacks; the other per-period streams are taken subscriptions
(:func:`~pneumatic_arc.nodes.inputs.taken_subscription`: no executor sees them), and the recorder
takes what they hold at each valve A command, every 0.1 s and at close. Valve B's command is one
of them so that it comes with the time its controller sent it, and so is valve A's where a
closed-loop controller sends it (a second, called-back reader of the topic then wakes the
recorder: one reception more a period, for the live changes of that controller); ``/parameter_events`` (what every
node says of its parameters, recorded as ``ros2 bag record`` does) is another, placed at the session time
of the first period its node answered after the change (:mod:`pneumatic_arc.bag.event_time`). A message
then costs a take, not a wake-up of the process (docs/explanation/realtime.md), and a
recorder starved of CPU (on idle time, in real time) catches up a period's streams in one go instead of losing the
best-effort ones from its queues.
"""

from __future__ import annotations

import importlib
import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from rcl_interfaces.msg import ParameterEvent
from rclpy.node import Node
from rclpy.qos import qos_profile_parameter_events
from std_msgs.msg import Bool, String

from pneumatic_arc import __version__
from pneumatic_arc.bag.event_time import EventTimes, event_origin
from pneumatic_arc.bag.topics import PARAMETER_EVENTS, TIMING_TOPICS, TOPICS
from pneumatic_arc.bag.writer import BagWriter
from pneumatic_arc.bounds import MAX_YAML_BYTES, read_text
from pneumatic_arc.control import registry
from pneumatic_arc.experiment import config as config_file
from pneumatic_arc.experiment import footprint
from pneumatic_arc.experiment import scenario as scenario_file
from pneumatic_arc.nodes.inputs import give_back, take_raw_sent, taken_subscription
from pneumatic_arc.nodes.loop import run_node
from pneumatic_arc.nodes.messages import header_stamp_ns, steady_clock
from pneumatic_arc.nodes.parameters import declare, declare_required
from pneumatic_arc.nodes.qos import (
    COMMAND_TOPICS,
    PREVIEW_QOS,
    READY_QOS,
    REALTIME_QOS,
    REALTIME_TOPIC,
    SENSOR_TOPICS,
    STATE_QOS,
    command_qos,
    sensor_qos,
)
from pneumatic_arc.nodes.runtime import Runtime


def message_class(msgtype: str) -> Any:
    """The rclpy message class of 'pkg/msg/Name'."""
    package, _, name = msgtype.split('/')
    return getattr(importlib.import_module(f'{package}.msg'), name)


def stored_text(path: str) -> str:
    """The text of a file the bag keeps (a parameter file, a model file), read within the YAML size
    bound; an unreadable one is a ValueError naming it (the node's one-sentence start error)."""
    try:
        return read_text(Path(path), MAX_YAML_BYTES, 'a file the bag keeps')
    except (OSError, UnicodeDecodeError) as exc:
        msg = f'{path}: cannot read it ({exc}).'
        raise ValueError(msg) from None


PACER = '/valve_a/command'
"""Its arrival wakes the recorder, which then takes the other streams (valve B's command of the same
period at the latest with the next)."""
STOP_WAIT_S = 0.5
"""Asked to stop (a signal), the recorder waits this long at most for the bridge's last messages."""


class RecorderNode(Node):
    """Raw subscriptions to TOPICS into a BagWriter."""

    def __init__(self) -> None:
        super().__init__('recorder_node')
        self.runtime = Runtime(self)
        bag = declare_required(self, 'bag_path', 'bag directory to create (must not exist)', example='DIR')
        path = declare_required(self, 'scenario_file', 'scenario YAML, stored in the bag', example='FILE.yaml')
        params_files = declare(self, 'params_files', [''], 'parameter files of the session, stored in the bag')
        controller = declare(self, 'controller', '', "valve B's controller (arc | pid), stored in the bag")
        motion = declare(self, 'motion_controller', 'open_loop', "valve A's controller, stored in the bag")
        revision = declare(self, 'git_revision', 'unknown', 'git revision of the code, stored in the bag')
        composed = declare(self, 'composed', False, 'every node in one process (composed_session), stored in the bag')
        intra = declare(self, 'use_intra_process_comms', True,
                        'composed: the per-period topics handed over in the process, stored in the bag')
        models = {'area_map': declare(self, 'area_map_file', str(config_file.DEFAULT_AREA_MAP),
                                      'valve A_e(u) map of the session, stored in the bag'),
                  'flow_model': declare(self, 'flow_model_file', str(config_file.DEFAULT_FLOW_MODEL),
                                        'a_in, a_out of the session, stored in the bag')}
        sc = scenario_file.load(path)
        footprint.check(sc, footprint.recorder_need(Path(bag)))
        self.steps = sc.steps
        self.period_ns = round(1e9 / sc.control_rate_hz)
        custom = {'scenario': Path(path).read_text(), 'scenario_file': path, 'controller': controller,
                  'motion_controller': motion,
                  'control_rate_hz': repr(sc.control_rate_hz), 'steps': str(sc.steps),
                  'package_version': __version__, 'git_revision': revision, 'composed': str(composed).lower(),
                  'intra_process': str(bool(composed and intra)).lower()}
        for i, f in enumerate(p for p in params_files if p):
            custom[f'parameters_{i}'] = stored_text(f)
        custom.update({key: stored_text(f) for key, f in models.items()})
        if Path(bag).exists():  # said as this node is started; a session says it first, as its command line has it
            msg = (f'recorder_node: bag_path {bag} exists already, not overwriting; give bag_path a directory that '
                   'does not exist (the session launch file: bag:=DIR).')
            raise ValueError(msg)
        self._bag, self._custom = Path(bag), custom
        self._writer: BagWriter | None = None
        self.seen: dict[str, int] = {}
        self._wall_anchored = False
        self.finished = False
        self.exit_status = 0
        self._closed = True
        """No bag open: not started yet (:meth:`start`), or closed."""
        self._bridge_done = False
        """The bridge's statistics came (rig/info at its end): everything it sent is on its way."""
        self._stop_asked_at: float | None = None
        self._last_at: float | None = None
        sensors, commands = sensor_qos(self, recorder=True), command_qos(self)
        self.subscriptions_by_topic = {}
        # the per-period streams but the pacer are taken, not called back: no executor sees their
        # subscriptions, so a message there wakes nobody (module docstring)
        self.polled: list[tuple[str, Any]] = []
        # the session's topics: every one but the states of the controllers that are not running
        running = {registry.spec(name).state_topic for name in (controller, motion) if name in registry.REGISTRY}
        # a closed-loop valve A controller takes live changes that replay applies: they need its send times
        timed_valve_a = motion in registry.REGISTRY and registry.spec(motion).closed_loop_motion
        idle = set(registry.state_topics()) - running if controller in registry.REGISTRY else set()
        self.expected = [t for t in TOPICS if t not in idle]
        for topic in self.expected:
            msgtype = TOPICS[topic]
            name = topic.lstrip('/')
            qos = (sensors if name in SENSOR_TOPICS else commands if name in COMMAND_TOPICS
                   else PREVIEW_QOS if name == 'reference/preview' else STATE_QOS)
            if topic == '/reference/preview' or (topic == PACER and not timed_valve_a):
                sub = self.create_subscription(message_class(msgtype), topic, self._callback(topic), qos, raw=True)
            else:
                sub = taken_subscription(self, message_class(msgtype), topic, qos)
                self.polled.append((topic, sub))
            self.subscriptions_by_topic[topic] = sub
        if timed_valve_a:  # valve A's commands are taken with their send times; a second reader of them wakes it
            self.create_subscription(message_class(TOPICS[PACER]), PACER, lambda _data: self._drain(), commands,
                                     raw=True)
        # the bridge's rig: which backend, the target's identity and limits, and at the end its statistics
        self.create_subscription(String, 'rig/info', self._on_rig_info, READY_QOS)
        # what real-time set-up each process of the session got (one latched message per process)
        self.realtime: dict[str, Any] = {}
        self.create_subscription(String, REALTIME_TOPIC, self._on_realtime, REALTIME_QOS)
        # what every node says of its parameters, at the session time each event arrived in
        self.events = EventTimes(self.period_ns)
        self._timing: dict[str, tuple[str, ...]] = {}
        # taken with the time each event was published (the EventsExecutor passes a callback no message info)
        self.parameter_events = taken_subscription(self, ParameterEvent, PARAMETER_EVENTS,
                                                   qos_profile_parameter_events)
        self.ready_pub = self.create_publisher(Bool, 'recorder/ready', READY_QOS)
        self._ready = False
        self.create_timer(0.1, self._on_timer, clock=steady_clock())  # readiness is looked for before /clock runs

    def start(self) -> None:
        """Create the bag: once the process's parameters are checked (:class:`pneumatic_arc.nodes.loop.Starting`),
        so a node refused at start-up leaves no bag behind."""
        self._writer = BagWriter(self._bag, self._custom)
        self._closed = False

    @property
    def writer(self) -> BagWriter:
        """The bag :meth:`start` created."""
        if self._writer is None:
            msg = 'recorder_node: the bag is not open before start()'
            raise RuntimeError(msg)
        return self._writer

    def _on_rig_info(self, msg: String) -> None:
        if self._closed:
            return
        self.writer.set_custom('rig', msg.data)
        info = json.loads(msg.data)
        if 'statistics' in info:
            self._bridge_done = True
            self.finished = self.finished or self._stop_asked_at is not None
        mode = info.get('mode')
        if mode:
            self.writer.set_custom('mode', str(mode))  # lockstep | realtime: how the periods were timed

    def _on_realtime(self, msg: String) -> None:
        if self._closed:
            return
        got = json.loads(msg.data)
        self.realtime[f"{got.get('process')}[{got.get('pid')}]"] = got
        self.writer.set_custom('realtime', json.dumps(self.realtime, sort_keys=True))

    def _callback(self, topic: str) -> Callable[[Any], None]:
        return lambda data: self._on_raw(topic, data)

    def _drain(self) -> None:
        """Write what the taken streams hold (the pacer's callback, the 0.1 s timer, and at close)."""
        if self._closed:
            return
        for topic, sub in self.polled:
            for data, sent_ns in take_raw_sent(sub):
                self._write(topic, data, sent_ns)
        for data, sent_ns in take_raw_sent(self.parameter_events):  # after the period messages they follow
            self._write_events(self.events.arrived(bytes(data), self._timing_topics(event_origin(data)[1]), sent_ns))

    def _on_raw(self, topic: str, data: bytes) -> None:
        if topic == PACER:
            self._drain()
        self._write(topic, data)

    def _write(self, topic: str, data: bytes, sent_ns: int | None = None) -> None:
        ns = header_stamp_ns(data)
        if ns <= self.seen.get(topic, -1):
            return
        self.seen[topic] = ns
        self.writer.write(topic, ns, bytes(data))
        if sent_ns is not None and topic in TIMING_TOPICS:
            self._write_events(self.events.sent(topic, ns, sent_ns))
            if topic == '/rig/sample' and not self._wall_anchored:
                # where session time sits on the bridge host's wall clock: the first sample's publication
                self._wall_anchored = True
                self.writer.set_custom('wall_clock_at_sample_ns', json.dumps({'stamp_ns': ns, 'wall_ns': sent_ns}))
        if topic == '/valve_b/command':
            k = ns // self.period_ns
            self.runtime.cpu.tick(k)
            if k >= self.steps - 1:
                self._last_at = time.monotonic()

    def _write_events(self, placed: list[tuple[int, bytes]]) -> None:
        for ns, data in placed:
            self.writer.write(PARAMETER_EVENTS, ns, data)

    def _timing_topics(self, node: str) -> tuple[str, ...]:
        """The timing topics ``node`` (fully qualified) is the one publisher of, as the ROS graph says."""
        if node not in self._timing:
            mine = tuple(t for t in TIMING_TOPICS if [f"{i.node_namespace.rstrip('/')}/{i.node_name}"
                                                      for i in self.get_publishers_info_by_topic(t)] == [node])
            if not mine:
                return ()  # not (yet) a publisher of one: asked again at its next event
            self._timing[node] = mine
        return self._timing[node]

    def _on_timer(self) -> None:
        self._drain()
        if not self._ready and all(self.subscriptions_by_topic[t].get_publisher_count() >= 1 for t in self.expected):
            # every publisher of the session is matched: nothing from step 0 on can be missed
            self._ready = True
            self.ready_pub.publish(Bool(data=True))
            self.get_logger().info('recording: every topic of the session is matched')
        if self._last_at is not None and time.monotonic() - self._last_at > 0.3:
            self.finished = True
        if self._stop_asked_at is not None and time.monotonic() - self._stop_asked_at > STOP_WAIT_S:
            self.finished = True

    def request_stop(self) -> None:
        """The process was told to stop (:class:`~pneumatic_arc.nodes.loop.Stoppable`): record on until the
        bridge's last statistics are in (its safe-state samples came before them), :data:`STOP_WAIT_S` at most."""
        if self._stop_asked_at is None:
            self._stop_asked_at = time.monotonic()
        self.finished = self.finished or self._bridge_done

    def close(self) -> None:
        """Index and metadata: called on every clean exit, finished or interrupted."""
        if self._closed:
            return
        self._drain()
        # a bag whose last period never came in is partial however it ended (bag/reader.py reads this)
        self.writer.set_custom('session_end', 'finished' if self._last_at is not None else 'stopped')
        self._write_events(self.events.close())
        self._closed = True
        self.writer.close()
        self.get_logger().info(f'bag closed: {self.writer.count} messages')

    def destroy_node(self) -> None:
        give_back(self, [*(sub for _, sub in self.polled), self.parameter_events])
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node(RecorderNode, args)


if __name__ == '__main__':
    raise SystemExit(main())

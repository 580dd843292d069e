"""plant_node: the rig bridge, a managed (lifecycle) node around :class:`~pneumatic_arc.rig.bridge.session.Bridge`.

``backend:=sim`` (default) is the simulator in this process; ``backend:=udp`` an I/O target at
``rig_address`` speaking docs/rig_protocol.md (``pneumatic-arc rig-target`` or a real rig); any other
name a backend installed as a plug-in (docs/rig_backends.md). The session's decisions (command
pairs, the guards, the counts, the safe state, the end) are the Bridge's, ROS-free; this node
turns them into messages: it takes the valve commands, publishes what the bridge hands it, keeps
the lifecycle, /diagnostics and the statistics file.

Lifecycle: configure opens the backend and handshakes with the rig; activate lets commands
through (the rig starts sampling once the graph is connected); deactivate puts both valves in
the safe state; cleanup closes the backend. With ``autostart`` (default) the node configures and
activates itself at start-up; with ``autostart:=false`` drive it with ``ros2 lifecycle set``.

Per sample it publishes one rig/sample (and, simulated, its truth: one rig/truth every ten samples,
:mod:`pneumatic_arc.nodes.batches`) and takes one valve_a/command and one valve_b/command; /clock
goes out at ``clock_rate_hz``. A backend whose samples fall due at deadlines it knows (the simulator
in real time) has its commands taken at those deadlines
(:func:`pneumatic_arc.nodes.inputs.taken_subscription`): a command wakes nobody, and its latency
is counted to the time the middleware received it.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable
from typing import Any

from pneumatic_arc_msgs.msg import RigSample, RigTruth, ValveCommand
from rclpy.lifecycle import LifecycleNode, State, TransitionCallbackReturn
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Bool, String

from pneumatic_arc import strict_json
from pneumatic_arc.experiment import scenario as scenario_file
from pneumatic_arc.nodes.batches import PointBatch
from pneumatic_arc.nodes.diagnostics import Diagnostics
from pneumatic_arc.nodes.inputs import give_back, take_raw_received, taken_subscription
from pneumatic_arc.nodes.loop import run_node
from pneumatic_arc.nodes.loop_log import LoopLogger
from pneumatic_arc.nodes.messages import SAMPLE, VALVE, stamp
from pneumatic_arc.nodes.parameters import DataclassParameters, declare_required
from pneumatic_arc.nodes.qos import READY_QOS, command_qos, sensor_qos
from pneumatic_arc.nodes.runtime import Runtime
from pneumatic_arc.rig.bridge.backend import Reading, RigError
from pneumatic_arc.rig.bridge.params import FIELDS, BridgeParams
from pneumatic_arc.rig.bridge.session import Bridge


class PlantNode(LifecycleNode):
    """The bridge between the graph's topics and a rig backend."""

    def __init__(self) -> None:
        super().__init__('plant_node')
        self.runtime = Runtime(self)
        self.runtime.extra = self._stats
        qos = sensor_qos(self)
        path = declare_required(self, 'scenario_file', 'scenario YAML: the period, the length and (sim) the plant',
                                example='FILE.yaml')
        self.cfg: BridgeParams = DataclassParameters(self, BridgeParams(), read_only=FIELDS).value
        cfg = self.cfg
        self.scenario = sc = scenario_file.load(path)
        cfg.check_against(period_s=sc.period_s, control_rate_hz=sc.control_rate_hz,
                          ambient_pa=sc.plant.ambient_pressure_pa, sensor_range_pa=sc.plant.pressure_sensor_range_pa)
        # a backend that does not load, or parameters it cannot use (a bad rig_address), is a start error
        self.bridge = bridge = Bridge(cfg, sc, self)
        bridge.wake = lambda: self.wake_loop()
        self.period_ns = bridge.period_ns
        self.clock_every = round(sc.control_rate_hz / cfg.clock_rate_hz) if cfg.clock_rate_hz > 0 else 0
        self.loop_log = LoopLogger(self, 'plant_node')
        self._recorder_ready = False
        # a remote rig's bridge is idle from its datagram out to the next sample in: its status goes then
        # (:meth:`_after`); a rig that samples at the bridge's own deadlines wakes only there
        self.diagnostics = Diagnostics(self, bridge.health, deferred=bridge.backend_class.waits)
        self.variance_pa2 = sc.plant.pressure_noise_std_pa ** 2
        self.sample_cdr = b''
        """The newest rig/sample, serialized (re-published as it is)."""
        self.pub_sample = self.create_publisher(RigSample, 'rig/sample', qos)
        self.pub_truth = self.create_publisher(RigTruth, 'rig/truth', qos)
        self.truth = PointBatch('RigTruth', self.period_ns, lambda data: self.outbox.append((self.pub_truth, data)))
        self.pub_clock = self.create_publisher(Clock, '/clock', qos)
        self._clock_wanted = False
        """A subscriber of /clock is matched (looked at every 50 ms): only then is it published."""
        self.clock_messages = 0
        self.pub_info = self.create_publisher(String, 'rig/info', READY_QOS)
        self.create_subscription(Bool, 'recorder/ready', self._on_recorder_ready, READY_QOS)
        self.taken: list[tuple[str, Any]] = []
        """Commands taken at the rig's deadlines (no callback), where the bridge takes them there."""
        commands = command_qos(self, bridge=True)
        for valve in ('a', 'b'):
            topic = f'valve_{valve}/command'
            if bridge.takes_commands_at_deadlines:
                self.taken.append((valve, taken_subscription(self, ValveCommand, topic, commands)))
            else:
                self.create_subscription(ValveCommand, topic, self._command_callback(valve), commands, raw=True)
        # a backend with its own receiving thread hands samples over from there (the EventsExecutor
        # has no guard conditions); the lock keeps that thread and the executor's callbacks apart
        self.lock = threading.RLock()
        self.outbox: deque[tuple[Any, Any]] = deque()
        """Messages to publish once the lock is released (see :meth:`_flush`)."""
        self._configure_error = ''
        self.wake_loop: Callable[[], None] = lambda: None
        """Set by the spin loop (:func:`pneumatic_arc.nodes.loop.spin`): the next deadline moved earlier."""

    # --- what the loop and the session read ----------------------------------------------------
    @property
    def finished(self) -> bool:
        return self.bridge.finished

    @property
    def failure(self) -> str | None:
        return self.bridge.failure

    @property
    def exit_status(self) -> int:
        return self.bridge.exit_status

    @property
    def finished_at_s(self) -> float:
        """Monotonic time the bridge finished."""
        return self.bridge.times.finished_at

    def start(self) -> None:
        """With ``autostart``, configure (open the rig) and activate: called once the process's parameters
        are checked (:class:`pneumatic_arc.nodes.loop.Starting`). A rig that cannot be reached is a start
        error (one sentence, exit 2)."""
        if self.cfg.autostart:
            self.trigger_configure()
            if self.bridge.backend is None:
                raise RigError(self._configure_error or f'plant_node: the rig at {self.cfg.rig_address} could not be '
                               'configured (the log above says why).')
            self.trigger_activate()

    # --- lifecycle -------------------------------------------------------------------------------
    def on_configure(self, state: State) -> TransitionCallbackReturn:
        try:
            self.bridge.configure(self._on_notify)
        except OSError as exc:  # the socket refused the address (no route, no such interface)
            why = exc.strerror or str(exc)
            self._configure_error = f'plant_node: cannot reach the rig at {self.cfg.rig_address}: {why}.'
            if not self.cfg.autostart:
                self.get_logger().error(self._configure_error)
            return TransitionCallbackReturn.FAILURE
        except RigError as exc:
            self._configure_error = str(exc)
            if not self.cfg.autostart:  # else it is the start error, said once by the entry point
                self.get_logger().error(str(exc))
            return TransitionCallbackReturn.FAILURE
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: State) -> TransitionCallbackReturn:
        self.bridge.activate()
        return super().on_activate(state)

    def on_deactivate(self, state: State) -> TransitionCallbackReturn:
        with self.lock:
            self.bridge.deactivate()
        self.get_logger().info('deactivated: both valves in the safe state')
        return super().on_deactivate(state)

    def on_cleanup(self, state: State) -> TransitionCallbackReturn:
        self.close()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: State) -> TransitionCallbackReturn:
        self.close()
        return TransitionCallbackReturn.SUCCESS

    def close(self) -> None:
        """Release the rig (the valves stay in the safe state: the rig's watchdog sees to it)."""
        with self.lock:
            backend = self.bridge.release()
            self.truth.flush()
        if backend is not None:
            backend.close()  # joins the backend's thread: not under the lock that thread may be waiting for
        self.bridge.closed(backend)
        self._flush()

    # --- what the bridge hands out (:class:`~pneumatic_arc.rig.bridge.session.BridgeOutput`) -------
    def sample(self, r: Reading, status: int, stamp_ns: int) -> None:
        """rig/sample (and /clock, and the simulator's truth after it), queued for :meth:`_flush`."""
        self.sample_cdr = SAMPLE.pack(stamp_ns, r.pressure_a_pa, r.pressure_b_pa, r.supply_pressure_pa,
                                      self.variance_pa2, r.position_m, r.velocity_m_per_s, status, r.valve_a_applied_v,
                                      r.valve_b_applied_v)
        self.runtime.cpu.tick(r.index)
        self.outbox.append((self.pub_sample, self.sample_cdr))
        if self._clock_wanted and r.index % self.clock_every == 0:
            self.outbox.append((self.pub_clock, Clock(clock=stamp(stamp_ns))))
            self.clock_messages += 1
        t = r.truth
        if t is not None:  # after the sample: the control chain's message goes first
            self.truth.add(stamp_ns, (t.pressure_a_pa, t.pressure_b_pa, t.supply_pressure_pa, t.position_m,
                                      t.velocity_m_per_s, t.temperature_b_k))

    def resend(self) -> None:
        """Queue the newest sample's messages; they go out by :meth:`_flush`, after the lock is released."""
        self.outbox.append((self.pub_sample, self.sample_cdr))
        k = self.bridge.k
        if self._clock_wanted and k % self.clock_every == 0:
            self.outbox.append((self.pub_clock, Clock(clock=stamp(k * self.period_ns))))
            self.clock_messages += 1

    def info(self, stats: dict[str, Any] | None) -> None:
        """rig/info (latched): the backend, the rig's identity and limits; at the end the session's statistics."""
        rig = self.bridge.info
        info: dict[str, Any] = {'backend': self.cfg.backend, 'address': self.cfg.rig_address, 'mode': self.cfg.mode,
                                'target': rig.as_dict() if rig else None}
        if stats is not None:
            info['statistics'] = stats
        self.outbox.append((self.pub_info, String(data=strict_json.dumps(info, default=str))))

    def log(self, level: str, text: str, *, in_loop: bool = False) -> None:
        if in_loop:  # through LoopLogger: nothing goes out before the period's sample
            self.loop_log(level, text)
            return
        logger = self.get_logger()  # rclpy fixes a call site's severity: one call each
        if level == 'error':
            logger.error(text)
        elif level == 'warning':
            logger.warning(text)
        else:
            logger.info(text)

    def graph_connected(self) -> bool:
        return (self.count_subscribers('rig/sample') >= self.cfg.expected_subscribers
                and self.count_publishers('valve_a/command') >= 1
                and self.count_publishers('valve_b/command') >= 1
                and (self._recorder_ready or not self.cfg.wait_for_recorder))

    def housekeeping(self) -> None:
        # /clock only while someone listens (looked at here, every 50 ms): unheard, its 100 publications a
        # second made the periods they fell in miss twice as often in real time (docs/explanation/realtime.md)
        self._clock_wanted = bool(self.clock_every) and self.pub_clock.get_subscription_count() > 0

    def statistics(self) -> dict[str, Any]:
        return {'clock_messages': self.clock_messages}

    def _stats(self) -> dict[str, Any]:
        return self.bridge.stats()

    # --- samples in, commands in -------------------------------------------------------------------
    def _on_notify(self) -> None:
        with self.lock:
            self.bridge.pump()
        self._after()

    def _after(self) -> None:
        """What an entry point does once it has released the lock: publish, and release a finished rig."""
        bridge = self.bridge
        self._flush()
        if bridge.progress:
            self.loop_log('info', bridge.progress)
            bridge.progress = ''
        if bridge.diagnose_now:
            bridge.diagnose_now = False
            self.diagnostics.publish_now()
        elif bridge.backend is not None and bridge.backend.waits and 0 <= bridge.k <= bridge.pairs.answered:
            self.diagnostics.publish_if_due()  # the newest sample is answered: nothing due until the next
        if bridge.finished and bridge.backend is not None:
            self.close()

    def _flush(self) -> None:
        """Publish what is queued. Never under the lock: a publication from the backend's thread must not
        wait on the middleware while the executor's thread, in a callback, waits for the lock."""
        while True:
            try:
                publisher, message = self.outbox.popleft()
            except IndexError:
                self.bridge.timing.published(time.monotonic())  # a remote rig's newest sample, if it was not yet
                return
            publisher.publish(message)

    def _on_recorder_ready(self, msg: Bool) -> None:
        self._recorder_ready = bool(msg.data)

    def _command_callback(self, valve: str) -> Callable[[bytes], None]:
        return lambda data: self._on_command(valve, *VALVE.unpack(data))

    def _on_command(self, valve: str, ns: int, command: Any) -> None:
        with self.lock:
            self.bridge.command(valve, ns, command.voltage_v, time.time_ns())
        self._after()

    def _take_commands(self) -> None:
        """The commands that came since the last deadline, where the bridge takes them at its deadlines."""
        for valve, sub in self.taken:
            for data, received_ns in take_raw_received(sub):
                ns, command = VALVE.unpack(data)
                self.bridge.command(valve, ns, command.voltage_v, received_ns)

    # --- the loop (:class:`~pneumatic_arc.nodes.loop.Clocked`, :class:`~pneumatic_arc.nodes.loop.BackendWaiter`) --
    def next_deadline(self) -> float:
        """Monotonic time of the next thing the loop must do (the spin loop sleeps until then)."""
        return self.bridge.next_deadline()

    def should_wait(self) -> bool:
        """True when the loop should block in the backend (:meth:`wait_backend`) rather than in its executor
        (:meth:`pneumatic_arc.rig.bridge.session.Bridge.should_wait`)."""
        return self.bridge.should_wait()

    def wait_backend(self, until_s: float) -> None:
        """Block in the backend until a sample or the monotonic time ``until_s``; publish what came."""
        backend = self.bridge.backend
        if backend is None:
            return
        k = self.bridge.k
        backend.wait(until_s)
        with self.lock:
            self.bridge.pump()
        self._after()
        if self.bridge.k != k:
            self.wake_loop()  # the round's deadline is now the next sample's

    def on_deadline(self) -> None:
        """Start-up and re-sends (every 50 ms), and whatever sample the backend has due."""
        with self.lock:
            if not self.bridge.finished:
                self._take_commands()
            self.bridge.on_deadline()
        self._after()

    def request_stop(self) -> None:
        """The process was told to stop (a signal; :class:`~pneumatic_arc.nodes.loop.Stoppable`): the
        bridge's orderly stop (:meth:`pneumatic_arc.rig.bridge.session.Bridge.request_stop`)."""
        with self.lock:
            self.bridge.request_stop()
        self._after()

    def destroy_node(self) -> None:
        give_back(self, [sub for _, sub in self.taken])
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node(PlantNode, args)


if __name__ == '__main__':
    raise SystemExit(main())

"""plant_node: the rig bridge, a managed (lifecycle) node with a backend behind it.

``backend:=sim`` (default) is the simulator in this process; ``backend:=udp`` an I/O target at
``rig_address`` speaking docs/rig_protocol.md (``pneumatic-arc rig-target`` or a real rig). The
backend does I/O only (:mod:`pneumatic_arc.rig.backend`); this node keeps what is the same for
every rig: the topics, the timing statistics, the safe state on stale commands, the over-pressure
interlock and /diagnostics.

Lifecycle: configure opens the backend and handshakes with the rig; activate lets commands
through (the rig starts sampling once the graph is connected); deactivate puts both valves in
the safe state; cleanup closes the backend. With ``autostart`` (default) the node configures and
activates itself at start-up; with ``autostart:=false`` drive it with ``ros2 lifecycle set``.

Per sample it publishes one rig/sample (and, simulated, its truth: one rig/truth every ten samples,
:mod:`pneumatic_arc.nodes.batches`) and takes one
valve_a/command and one valve_b/command; /clock goes out at ``clock_rate_hz``.
lockstep: the rig integrates a period once both commands answering the sample are in.
realtime: the rig keeps the clock; a command older than ``command_timeout_s`` at a sample puts
both valves in the safe state (the rig's own watchdog, set to the same time, does it too). The
simulator applies the newest command at each period's deadline, so there its commands are taken
subscriptions (:func:`pneumatic_arc.nodes.inputs.taken_subscription`), taken at the deadline: a
command wakes nobody, and its latency is counted to the time the middleware received it.
"""

from __future__ import annotations

import dataclasses
import math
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
from pneumatic_arc.rig.backend import Backend, LinkSetup, Reading, RigError, TargetInfo
from pneumatic_arc.rig.bridge_params import FIELDS, BridgeParams
from pneumatic_arc.rig.bridge_timing import BridgeTiming
from pneumatic_arc.rig.command_pairs import CommandPairs
from pneumatic_arc.rig.interlock import Interlock
from pneumatic_arc.rig.period_counts import PeriodCounts
from pneumatic_arc.rig.session_summary import finished_line

SAFE, INTERLOCK, VENTING, OVERRUN = (RigSample.STATUS_SAFE_STATE, RigSample.STATUS_INTERLOCK,
                                     RigSample.STATUS_VENTING, RigSample.STATUS_OVERRUN)
LATE_POLL_S = 2e-4
"""A backend that waits, real time, commands late: the socket is looked at this often for the next sample."""
FINAL_GRACE_S = 0.5
"""udp: after the last period's command the rig has this long to send its statistics and BYE."""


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
        self.setup = LinkSetup(cfg.mode, sc.period_s, cfg.command_timeout_s, cfg.safe_voltage_v)
        if cfg.backend == 'udp':
            from pneumatic_arc.rig.udp import resolve_address
            try:
                self.address = resolve_address(cfg.rig_address)  # a bad or unresolvable address is a start error
            except ValueError as exc:
                raise ValueError(f'plant_node: rig_address {exc}.') from None
        self.period_ns = round(1e9 / sc.control_rate_hz)
        self.clock_every = round(sc.control_rate_hz / cfg.clock_rate_hz) if cfg.clock_rate_hz > 0 else 0
        self.steps = sc.steps
        self.backend: Backend | None = None
        self.info: TargetInfo | None = None
        self.active = False
        self.k = -1
        self.finished = False
        self.stopping = False
        """Asked to stop (:meth:`request_stop`): every sample is answered with the safe state until one shows it."""
        self._safe_from = -1
        """Stopping: the first sample answered with the safe state (a later sample shows the rig held it)."""
        self._ending = False
        """The bridge has ended the session (:meth:`_end`) and waits for the rig's account of it."""
        self.failure: str | None = None
        self.exit_status = 0
        self.interlock = Interlock(cfg.max_pressure_b_pa, cfg.overpressure_margin_pa, interlock_bit=INTERLOCK,
                                   venting_bit=VENTING)
        self._reported_episodes = 0
        self._diagnose_now = False
        self._progress = ''
        """The progress line of the sample just read, logged after its publication."""
        self.loop_log = LoopLogger(self, 'plant_node')
        self._recorder_ready = False
        self.pairs = CommandPairs()
        """Both valves' commands by sample; ``pairs.answered`` is the newest sample answered."""
        self.fresh = False
        self.counts = PeriodCounts(self.period_ns)
        self._sent_at = 0.0
        self._started = False
        self._started_at = self._finished_at = 0.0
        self._last_command_at = time.monotonic()
        self._next_check = time.monotonic()
        self._look_at = 0.0
        """realtime, simulated, before the first answer: when to look for it next."""
        self._expect_at = math.inf
        """realtime, a backend that waits: when the next sample should be there (monotonic [s])."""
        self._looked_at = 0.0
        """When the loop last looked for a sample (:meth:`on_deadline`, monotonic [s])."""
        self.timing = BridgeTiming()
        """Real time: where the bridge's part of each period goes (rig/bridge_timing.py)."""
        self._status = 0
        self._last_measured_b = 0.0
        # a remote rig's bridge is idle from its datagram out to the next sample in: its status goes then
        # (:meth:`_after`); the simulator's wakes only at its deadlines, where the next sample is due
        self.diagnostics = Diagnostics(self, self._report, deferred=cfg.backend == 'udp')
        self.variance_pa2 = sc.plant.pressure_noise_std_pa ** 2
        self.sample = b''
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
        """realtime, simulated: the command subscriptions, taken at each deadline (no callback)."""
        commands = command_qos(self, bridge=True)
        for valve in ('a', 'b'):
            topic = f'valve_{valve}/command'
            if cfg.mode == 'realtime' and cfg.backend == 'sim':
                self.taken.append((valve, taken_subscription(self, ValveCommand, topic, commands)))
            else:
                self.create_subscription(ValveCommand, topic, self._command_callback(valve), commands, raw=True)
        # a backend with its own receiving thread hands samples over from there (the EventsExecutor
        # has no guard conditions); the lock keeps that thread and the executor's callbacks apart
        self.lock = threading.RLock()
        self.outbox: deque[tuple[Any, Any]] = deque()
        """Messages to publish once the lock is released (see :meth:`_flush`)."""
        self._configure_error = ''
        self.link_stats: dict[str, Any] | None = None
        self._last_answered_at: float | None = None
        self.wake_loop: Callable[[], None] = lambda: None
        """Set by the spin loop (:func:`pneumatic_arc.nodes.loop.spin`): the next deadline moved earlier."""

    def start(self) -> None:
        """With ``autostart``, configure (open the rig) and activate: called once the process's parameters
        are checked (:class:`pneumatic_arc.nodes.loop.Starting`). A rig that cannot be reached is a start
        error (one sentence, exit 2)."""
        if self.cfg.autostart:
            self.trigger_configure()
            if self.backend is None:
                raise RigError(self._configure_error or f'plant_node: the rig at {self.cfg.rig_address} could not be '
                               'configured (the log above says why).')
            self.trigger_activate()

    # --- lifecycle -------------------------------------------------------------------------------
    def _configure(self) -> None:
        """Open the backend and handshake with the rig (raises RigError)."""
        if self.cfg.backend == 'udp':
            from pneumatic_arc.rig.udp import UdpBackend
            backend: Backend = UdpBackend(self.address, silence_timeout_s=self.cfg.rig_silence_timeout_s)
        else:
            from pneumatic_arc.rig.sim import SimBackend
            backend = SimBackend(self.scenario, self.cfg.seed)
        self.info = backend.open(self.setup)
        if self.info.periods and self.info.periods != self.steps:
            self.get_logger().warning(f'the rig runs {self.info.periods} periods, the scenario {self.steps}')
            self.steps = self.info.periods
        backend.notify = self._on_notify
        self.backend = backend
        self._publish_info()
        self.get_logger().info(f'rig configured: {self.info.identity} ({self.cfg.backend}, {self.cfg.mode})')

    def _publish_info(self, stats: dict[str, Any] | None = None) -> None:
        """rig/info (latched): the backend, the rig's identity and limits; at the end the session's statistics."""
        info: dict[str, Any] = {'backend': self.cfg.backend, 'address': self.cfg.rig_address, 'mode': self.cfg.mode,
                                'target': self.info.as_dict() if self.info else None}
        if stats is not None:
            info['statistics'] = stats
        self.outbox.append((self.pub_info, String(data=strict_json.dumps(info, default=str))))

    def _set_active(self) -> None:
        self.active = True
        self._last_command_at = time.monotonic()

    def on_configure(self, state: State) -> TransitionCallbackReturn:
        try:
            self._configure()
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
        self._set_active()
        return super().on_activate(state)

    def on_deactivate(self, state: State) -> TransitionCallbackReturn:
        with self.lock:
            self.active = False
            if self.cfg.mode == 'lockstep' and 0 <= self.pairs.answered < self.k:
                self._answer_safe(self.k)  # the waiting sample: the rig holds the safe state over its period
            else:
                self._write_safe()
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
            backend, self.backend = self.backend, None
            self._write_safe(backend=backend)
            self.truth.flush()
        if backend is not None:
            backend.close()  # joins the backend's thread: not under the lock that thread may be waiting for
            if self.link_stats is None:  # however the node ends, its statistics carry the link's
                self.link_stats = dataclasses.asdict(backend.link)
        self._flush()

    # --- samples in: the period's publications ----------------------------------------------------
    def _on_notify(self) -> None:
        with self.lock:
            self._pump()
        self._after()

    def _pump(self) -> None:
        """Publish every sample the backend has; notice the end or a lost link."""
        backend = self.backend
        if backend is None:
            return
        while (reading := backend.read()) is not None:
            self._on_reading(reading)
        if backend.failure is not None and not self.finished:
            # nothing more to the rig but the end of the session (BYE, at close): a command now would answer a
            # sample answered already; the sentence says what keeps the valves safe
            self.failure = backend.failure
            self.get_logger().error(f'{backend.failure}; ending the session')
            self.exit_status = 1
            self.diagnostics.publish_now()  # ERROR: the rig link is lost
            self._finish()
        elif backend.finished and not self.finished:
            self._finish()

    def _on_reading(self, r: Reading) -> None:
        if r.index >= self.steps or self._ending:
            return  # past the session's length (a rig that runs until BYE), or the session is ending: not published
        now = time.monotonic()
        skipped = r.index - self.k - 1
        if self.k >= 0:
            self.counts.sample(skipped)
        self._last_measured_b = r.pressure_b_pa
        if self.cfg.mode == 'realtime' and self.pairs.answered >= 0:
            if not self.fresh:  # no new command since the last sample: the rig holds the old
                self.counts.missed(r.index, 1 + max(skipped, 0))
            self.fresh = False
            if not self.active or now - self._last_command_at > self.cfg.command_timeout_s:
                # never hold a stale command: both valves to the safe state until commands return
                self._write_safe(r.index)
                self.counts.safe_periods += 1 + max(skipped, 0)
                if self.stopping and self._safe_from < 0:
                    self._safe_from = r.index
        self.k = r.index
        if r.received_s is not None:
            self.timing.received(r.index, r.received_s, r.arrived_s)
            self._expect_at = r.received_s + self.period_ns * 1e-9
        status = self._status | r.status | (OVERRUN if skipped > 0 and self.pairs.answered >= 0 else 0)
        self._status = 0
        ns = r.index * self.period_ns
        self.sample = SAMPLE.pack(ns, r.pressure_a_pa, r.pressure_b_pa, r.supply_pressure_pa, self.variance_pa2,
                                  r.position_m, r.velocity_m_per_s, status, r.valve_a_applied_v, r.valve_b_applied_v)
        self.pairs.published(r.index, time.time_ns())  # wall clock, as the middleware stamps what it receives
        self.runtime.cpu.tick(r.index)
        tenth = max(1, self.steps // 10)
        if r.index and r.index % tenth < 1 + max(skipped, 0):
            # logged once the sample is out (:meth:`_after`), through LoopLogger: nothing goes before the sample
            self._progress = f'step {r.index}/{self.steps} ({r.index / self.steps:.0%})'
        self._publish()
        t = r.truth
        if t is not None:  # after the sample: the control chain's message goes first
            self.truth.add(ns, (t.pressure_a_pa, t.pressure_b_pa, t.supply_pressure_pa, t.position_m,
                                t.velocity_m_per_s, t.temperature_b_k))
        if self.stopping and 0 <= self._safe_from < r.index:
            self._end()  # this sample reports the safe state held over the period before it: the last one

    def _publish(self) -> None:
        """Queue the sample's messages; they go out by :meth:`_flush`, after the lock is released."""
        self.outbox.append((self.pub_sample, self.sample))
        if self._clock_wanted and self.k % self.clock_every == 0:
            self.outbox.append((self.pub_clock, Clock(clock=stamp(self.k * self.period_ns))))
            self.clock_messages += 1
        self._sent_at = time.monotonic()

    def _after(self) -> None:
        """What an entry point does once it has released the lock: publish, and release a finished rig."""
        self._flush()
        if self._progress:
            self.loop_log('info', self._progress)
            self._progress = ''
        if self._diagnose_now:
            self._diagnose_now = False
            self.diagnostics.publish_now()
        elif self.backend is not None and self.backend.waits and 0 <= self.k <= self.pairs.answered:
            self.diagnostics.publish_if_due()  # the newest sample is answered: nothing due until the next
        if self.finished and self.backend is not None:
            self.close()

    def _flush(self) -> None:
        """Publish what is queued. Never under the lock: a publication from the backend's thread must not
        wait on the middleware while the executor's thread, in a callback, waits for the lock."""
        while True:
            try:
                publisher, message = self.outbox.popleft()
            except IndexError:
                self.timing.published(time.monotonic())  # a remote rig's newest sample, if it was not yet
                return
            publisher.publish(message)

    def _on_recorder_ready(self, msg: Bool) -> None:
        self._recorder_ready = bool(msg.data)

    # --- commands out ----------------------------------------------------------------------------
    def _command_callback(self, valve: str) -> Callable[[bytes], None]:
        return lambda data: self._on_command(valve, *VALVE.unpack(data))

    def _on_command(self, valve: str, ns: int, command: Any) -> None:
        with self.lock:
            self._take_command(valve, ns, command, time.time_ns())
        self._after()

    def _take_commands(self) -> None:
        """realtime, simulated: take the commands that came since the last deadline."""
        for valve, sub in self.taken:
            for data, received_ns in take_raw_received(sub):
                self._take_command(valve, *VALVE.unpack(data), received_ns)

    def _take_command(self, valve: str, ns: int, command: Any, received_ns: int) -> None:
        k = ns // self.period_ns
        pair = self.pairs.put(valve, k, command.voltage_v, received_ns)
        if pair is not None and self.active and not self.finished:
            self._last_command_at = now = time.monotonic()
            self.fresh = True
            self.timing.commanded(k, now)
            self._write(k, *pair)

    def _write(self, k: int, u_a: float, u_b: float, *, safe: bool = False) -> None:
        """Both voltages answering sample k, through the interlock; then publish what the rig has."""
        if self.backend is None:
            return
        if self.pairs.answered < 0 and self.cfg.mode == 'realtime':
            self._started_at = time.monotonic()  # the rig's clock runs from the first answer
            self.wake_loop()  # the first deadline is now set: the spin loop must not sleep past it
        self.pairs.answer(k)
        self.backend.write(k, u_a, self._interlock(u_b), safe=safe)
        self.timing.sent(k, time.monotonic())
        self._pump()
        if k >= self.steps - 1 and not safe and not self.finished:
            if self.cfg.backend == 'sim':
                self._finish()
            elif self.info is not None and self.info.periods == 0:
                self._end()  # a rig that runs until BYE: the bridge ends the session and takes the rig's account
            elif self._last_answered_at is None:
                # a remote rig ends the session itself (its statistics, then BYE); wait a moment for it
                self._last_answered_at = time.monotonic()

    def _write_safe(self, k: int | None = None, backend: Backend | None = None) -> None:
        """Both valves to the safe state (through the interlock), answering sample k (default: the last)."""
        backend = backend if backend is not None else self.backend
        if backend is not None and self.pairs.answered >= 0:
            self._status |= SAFE
            backend.write(self.k if k is None else k, self.cfg.safe_voltage_v, self._interlock(self.cfg.safe_voltage_v),
                          safe=True)

    def _answer_safe(self, k: int) -> None:
        """Lockstep: answer the waiting sample k with the safe state. The rig holds it over the period, the
        next sample shows it, and the period counts as one in the safe state (``safe_state_periods``)."""
        self._write_safe(k)
        self.pairs.answer(k)
        self.counts.safe_periods += 1
        self._pump()

    def _interlock(self, command_b_v: float) -> float:
        """Valve B's command through the over-pressure interlock (:mod:`pneumatic_arc.rig.interlock`)."""
        measured = self._last_measured_b
        command, bits, began = self.interlock.apply(measured, command_b_v)
        self._status |= bits
        if began:
            self.loop_log('error', f'chamber B at {measured:.0f} Pa, above max_pressure_b_pa: venting')
            self._diagnose_now = True  # ERROR on /diagnostics at once, however short the episode
        return command

    # --- statistics and health -------------------------------------------------------------------
    def _report(self) -> tuple[int, str, dict[str, str]]:
        values = {'step': str(max(self.k, 0)), 'steps': str(self.steps),
                  **{k: str(v) for k, v in self.counts.as_dict().items() if k != 'missing_by_second'},
                  'overpressure_periods': str(self.interlock.periods), 'backend': self.cfg.backend,
                  'rig': self.info.identity if self.info else 'not configured'}
        if self.backend is not None:
            values.update({k: str(v) for k, v in dataclasses.asdict(self.backend.link).items() if k != 'extra'})
        if self.failure is not None:
            return 2, self.failure, values
        reported, self._reported_episodes = self._reported_episodes, self.interlock.episodes
        if self.interlock.venting or self.interlock.episodes > reported:
            # latched until reported: a venting episode shorter than the report period is still an ERROR
            return 2, f'chamber B over-pressure: venting ({self.interlock.episodes} episodes so far)', values
        if self._started and not self.finished and time.monotonic() - self._last_command_at > max(
                self.cfg.command_timeout_s, self.cfg.resend_timeout_s if self.cfg.mode == 'lockstep' else 0.0):
            safe = ', valves in the safe state' if self.cfg.mode == 'realtime' else ''
            return 1, 'valve commands stale' + safe, values
        return 0, 'ok', values

    def _stats(self) -> dict[str, Any]:
        # the wall time of the periods run: none before the graph connected (a bridge stopped while waiting)
        wall = (time.monotonic() if not self.finished else self._finished_at) - self._started_at if self._started \
            else 0.0
        sim = max(self.k + 1, 0) * self.period_ns * 1e-9
        stats: dict[str, Any] = {
            'mode': self.cfg.mode, 'backend': self.cfg.backend, 'steps': self.steps, 'wall_time_s': wall,
            'real_time_factor': sim / wall if wall > 0 else None,
            **self.counts.as_dict(),
            'overpressure_periods': self.interlock.periods, 'vent_episodes': self.interlock.episodes,
            'latency_p50_ms': self.pairs.latencies.percentile_ms(50.0),
            'latency_p99_ms': self.pairs.latencies.percentile_ms(99.0),
            'rig': self.info.as_dict() if self.info else None, 'failure': self.failure, 'stopped': self.stopping,
            'clock_messages': self.clock_messages}
        if self.link_stats is not None:
            stats['link'] = self.link_stats
        if (timing := self.timing.as_dict()) is not None:
            stats['bridge_timing'] = timing
        return stats

    def request_stop(self) -> None:
        """The process was told to stop (a signal; :class:`~pneumatic_arc.nodes.loop.Stoppable`): both valves
        to the safe state, and finish once a sample shows the rig held it, so the session's last samples
        (and its bag) carry the safe state. Lockstep answers the waiting sample with it; real time answers
        each new sample with it, as a deactivated bridge does. A rig that never got a command finishes at once."""
        with self.lock:
            if not (self.finished or self.stopping):
                self.stopping = True
                self.get_logger().info('stopping: both valves to the safe state')
                if self.backend is None or not self._started or self.pairs.answered < 0:
                    self._finish()
                else:
                    self.active = False
                    if self.cfg.mode == 'lockstep' and self.k > self.pairs.answered:
                        self._safe_from = self.k
                        self._answer_safe(self.k)
        self._after()

    def _end(self) -> None:
        """End the session from the bridge's side: the backend's BYE, then :meth:`_finish` once the rig has
        given its account (``backend.finished``, seen by :meth:`_pump`)."""
        if self._ending or self.finished:
            return
        self._ending = True
        if self.backend is None:
            self._finish()
            return
        self.backend.end()
        if self.backend.finished:
            self._finish()

    @property
    def finished_at_s(self) -> float:
        """Monotonic time the bridge finished."""
        return self._finished_at

    def _finish(self) -> None:
        if self.finished:
            return
        self.finished = True
        self._finished_at = time.monotonic()
        if self.backend is not None:
            self.link_stats = dataclasses.asdict(self.backend.link)
        self.truth.flush()
        stats = self._stats()
        self.get_logger().info(finished_line(stats))  # the whole statistics: the stats file and rig/info
        self._publish_info(stats)  # the rig is released by the entry point, once it has let go of the lock

    # --- the loop: start-up, re-sends, a simulator's clock -----------------------------------------
    def next_deadline(self) -> float:
        """Monotonic time of the next thing the loop must do (the spin loop sleeps until then)."""
        due = self.backend.next_due() if self.backend is not None else math.inf
        if self.taken and self._started and self.pairs.answered < 0:
            # the rig's clock runs from the first answer, which no callback announces: look each period
            due = self._look_at
        if self.backend is not None and self.backend.waits and self.active and 0 <= self.pairs.answered < self.k:
            # real time, the commands not in yet: block in the executor until the next sample is due,
            # then look at the socket every LATE_POLL_S (the executor may still hold the graph's work)
            due = max(self._expect_at, self._looked_at + LATE_POLL_S)
        return min(due, self._next_check)

    def should_wait(self) -> bool:
        """True when the loop should block in the backend (:meth:`wait_backend`) rather than in its executor:
        the newest sample is answered (or the bridge is deactivated: it answers each sample with the
        safe state itself), so the graph has nothing of this period left to do, and the sample that
        comes next is published the moment it is there, by the loop's own thread. A safe-state
        answer to stale commands does not count: the late commands must still be taken, or the
        bridge would never leave the safe state (the two-host test's cut link found that)."""
        backend = self.backend
        return (backend is not None and backend.waits and self._started and not self.finished
                and (self.pairs.answered >= self.k or not self.active))

    def wait_backend(self, until_s: float) -> None:
        """Block in the backend until a sample or the monotonic time ``until_s``; publish what came."""
        if self.backend is None:
            return
        k = self.k
        self.backend.wait(until_s)
        with self.lock:
            self._pump()
        self._after()
        if self.k != k:
            self.wake_loop()  # the round's deadline is now the next sample's

    def on_deadline(self) -> None:
        """Start-up and re-sends (every 50 ms), and whatever sample the backend has due."""
        with self.lock:
            self._on_deadline()
        self._after()

    def _on_deadline(self) -> None:
        if self.finished:
            self._next_check = math.inf
            return
        self._take_commands()
        self._pump()
        now = self._looked_at = time.monotonic()
        self._look_at = now + self.period_ns * 1e-9
        if now < self._next_check:
            return
        self._next_check = now + 0.05
        # /clock only while someone listens (looked at here, every 50 ms): unheard, its 100 publications a
        # second made the periods they fell in miss twice as often in real time (docs/explanation/realtime.md)
        self._clock_wanted = bool(self.clock_every) and self.pub_clock.get_subscription_count() > 0
        if self.backend is None or not self.active:
            return
        if self._last_answered_at is not None and now - self._last_answered_at > FINAL_GRACE_S:
            self.get_logger().warning(f'no end of session from the rig within {FINAL_GRACE_S} s of the last command')
            self._finish()
            return
        if not self._started:
            ready = (self.count_subscribers('rig/sample') >= self.cfg.expected_subscribers
                     and self.count_publishers('valve_a/command') >= 1
                     and self.count_publishers('valve_b/command') >= 1
                     and (self._recorder_ready or not self.cfg.wait_for_recorder))
            if ready:
                self._started = True
                self._started_at = time.monotonic()
                self._last_command_at = self._started_at
                self.get_logger().info(f'graph connected, running {self.steps} steps in {self.cfg.mode} mode')
                self.backend.start()
                self._pump()
            return
        if self.sample and now - self._sent_at > self.cfg.resend_timeout_s and (
                self.cfg.mode == 'lockstep' or self.pairs.answered < 0):
            # lockstep, or real time before the rig's clock runs: a subscriber that matched late gets it again
            self.counts.resends += 1
            self._publish()


    def destroy_node(self) -> None:
        give_back(self, [sub for _, sub in self.taken])
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node(PlantNode, args)


if __name__ == '__main__':
    raise SystemExit(main())

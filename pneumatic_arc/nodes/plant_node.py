"""plant_node: the rig bridge, here with the simulator (sim backend) behind it.

Per period it publishes one rig/sample (every sensor of the sample instant) and, in simulation,
one rig/truth, and takes one valve_a/command and one valve_b/command; /clock goes out at
``clock_rate_hz``, not every period.

lockstep (default): publish sample k, wait for both valve commands stamped k, integrate one
period, publish k+1. A step without an answer is re-sent after ``resend_timeout_s`` (so a
subscriber that matched late still gets it).

realtime: the node keeps the wall clock itself (the spin loop sleeps to each period's deadline;
no ROS timer, no busy-waiting). At each deadline it applies the newest commands, or the safe
state when they are older than ``command_timeout_s``, integrates, and publishes. A late tick is
an overrun: the plant integrates the time that really passed (whole periods), so the simulated
rig never runs on a slower clock than the wall.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

from pneumatic_arc_msgs.msg import RigSample, RigTruth, ValveCommand
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Bool

from plant_sim import Plant
from pneumatic_arc.experiment import scenario as scenario_file
from pneumatic_arc.nodes.common import (
    COMMAND_QOS,
    READY_QOS,
    SAMPLE,
    TRUTH,
    VALVE,
    Diagnostics,
    LatencyHistogram,
    Runtime,
    declare,
    run_node,
    sensor_qos,
    stamp,
)

SAFE, INTERLOCK, VENTING, OVERRUN = (RigSample.STATUS_SAFE_STATE, RigSample.STATUS_INTERLOCK,
                                     RigSample.STATUS_VENTING, RigSample.STATUS_OVERRUN)
VENT_RELEASE_PA = 20e3
"""The venting interlock releases this far below ``max_pressure_b_pa``."""


class PlantNode(Node):
    """Publishes the rig's samples and steps the simulator on the valve commands."""

    def __init__(self) -> None:
        super().__init__('plant_node')
        self.runtime = Runtime(self)
        self.runtime.extra = self._stats
        qos = sensor_qos(self)
        path = declare(self, 'scenario_file', '', 'scenario YAML the plant is built from')
        seed = declare(self, 'seed', -1, 'noise seed; -1: the scenario\'s')
        self.mode = declare(self, 'mode', 'lockstep', 'lockstep | realtime')
        self.expected_subscribers = declare(self, 'expected_subscribers', 1,
                                            'subscribers of rig/sample to wait for before step 0')
        self.resend_timeout_s = declare(self, 'resend_timeout_s', 0.5, 'lockstep: re-send an unanswered step after')
        self.wait_for_recorder = declare(self, 'wait_for_recorder', False,
                                         'start only once the recorder reports every topic matched')
        self.command_timeout_s = declare(self, 'command_timeout_s', 0.05,
                                         'realtime: commands older than this put both valves in the safe state [s]')
        self.safe_voltage_v = declare(self, 'safe_voltage_v', 5.0, 'safe state of both valves (5 V: closed centre)')
        self.max_pressure_b_pa = declare(self, 'max_pressure_b_pa', 8.0e5,
                                         'over-pressure limit: above it valve B vents chamber B [Pa abs]')
        self.overpressure_margin_pa = declare(self, 'overpressure_margin_pa', 20e3,
                                              'no charging of chamber B closer than this to the limit [Pa]')
        clock_rate_hz = declare(self, 'clock_rate_hz', 100.0, '/clock publications per simulated second; 0: none')
        if self.mode not in ('lockstep', 'realtime'):
            raise ValueError(f"plant_node: mode must be 'lockstep' or 'realtime', not {self.mode!r}.")
        self.scenario = sc = scenario_file.load(path)
        if not 0.0 <= clock_rate_hz <= sc.control_rate_hz:
            msg = (f'plant_node: clock_rate_hz = {clock_rate_hz} is impossible: it must be in 0..'
                   f'{sc.control_rate_hz:g} (the control rate).')
            raise ValueError(msg)
        p_d0, _ = sc.reference().sample(0.0)
        self.plant = Plant(sc.plant, seed=sc.seed if seed < 0 else seed, initial_pressure_b_pa=p_d0)
        self.period_s = sc.period_s
        self.period_ns = round(1e9 / sc.control_rate_hz)
        self.clock_every = round(sc.control_rate_hz / clock_rate_hz) if clock_rate_hz > 0 else 0
        self.steps = sc.steps
        self.k = 0
        self.finished = False
        self.overpressure_periods = 0
        self._venting = False
        self._recorder_ready = False
        self.commands: dict[str, dict[int, float]] = {'a': {}, 'b': {}}
        self.latest = {'a': 0.0, 'b': self.safe_voltage_v}
        self.latest_stamp = {'a': -1, 'b': -1}
        self.fresh = {'a': False, 'b': False}
        self._handshake_done = False
        self.missing = 0
        self.overruns = 0
        self.safe_periods = 0
        self.resends = 0
        self._sent_at = 0.0
        self._started = False
        self._started_at = 0.0
        self._t0 = 0.0
        self._finished_at = 0.0
        self._last_command_at = time.monotonic()
        self._next_check = time.monotonic()
        self.published_at: dict[int, float] = {}
        self.latencies = LatencyHistogram()
        self._status = 0
        self._last_measured_b = 0.0
        Diagnostics(self, self._report)
        self.variance_pa2 = sc.plant.pressure_noise_std_pa ** 2
        self.sample = self.truth = b''
        self.clock = Clock()
        self.pub_sample = self.create_publisher(RigSample, 'rig/sample', qos)
        self.pub_truth = self.create_publisher(RigTruth, 'rig/truth', qos)
        self.pub_clock = self.create_publisher(Clock, '/clock', qos)
        self.create_subscription(Bool, 'recorder/ready', self._on_recorder_ready, READY_QOS)
        for valve in ('a', 'b'):
            self.create_subscription(ValveCommand, f'valve_{valve}/command', self._command_callback(valve),
                                     COMMAND_QOS, raw=True)

    # --- the period's publications: one sample, one truth, /clock every clock_every periods ---------
    def _publish_step(self) -> None:
        ns = self.k * self.period_ns
        m, tr = self.plant.measure(), self.plant.truth()
        self._last_measured_b = m.pressure_b_pa
        self.sample = SAMPLE.pack(ns, m.pressure_a_pa, m.pressure_b_pa, m.supply_pressure_pa, self.variance_pa2,
                                  m.position_m, m.velocity_m_per_s, self._status)
        self.truth = TRUTH.pack(ns, tr.pressure_a_pa, tr.pressure_b_pa, tr.supply_pressure_pa, tr.position_m,
                                tr.velocity_m_per_s, tr.temperature_b_k)
        self.published_at[self.k] = time.monotonic()
        self.runtime.cpu.tick(self.k)
        self._resend()

    def _resend(self) -> None:
        self.pub_sample.publish(self.sample)
        self.pub_truth.publish(self.truth)
        if self.clock_every and self.k % self.clock_every == 0:
            self.clock.clock = stamp(self.k * self.period_ns)
            self.pub_clock.publish(self.clock)
        self._sent_at = time.monotonic()

    def _on_recorder_ready(self, msg: Bool) -> None:
        self._recorder_ready = bool(msg.data)

    def _interlock(self, command_b_v: float) -> float:
        """Over-pressure interlock on chamber B, on the measured pressure.

        Within ``overpressure_margin_pa`` below the limit, valve B may no longer charge (the command
        is held at the closed centre at most); above the limit it vents (0 V) until the pressure is
        ``VENT_RELEASE_PA`` below it. The margin covers what the tube and the spool still deliver.
        """
        measured = self._last_measured_b
        if measured > self.max_pressure_b_pa:
            if not self._venting:
                self.get_logger().error(f'chamber B at {measured:.0f} Pa, above max_pressure_b_pa: venting')
            self._venting = True
        elif measured < self.max_pressure_b_pa - VENT_RELEASE_PA:
            self._venting = False
        if self._venting:
            self.overpressure_periods += 1
            self._status |= VENTING
            return 0.0
        if measured > self.max_pressure_b_pa - self.overpressure_margin_pa and command_b_v > 5.0:
            self.overpressure_periods += 1
            self._status |= INTERLOCK
            return 5.0
        return command_b_v

    def _report(self) -> tuple[int, str, dict[str, str]]:
        values = {'step': str(self.k), 'steps': str(self.steps), 'missing_commands': str(self.missing),
                  'safe_state_periods': str(self.safe_periods), 'overpressure_periods': str(self.overpressure_periods),
                  'overruns': str(self.overruns), 'resends': str(self.resends)}
        if self._venting:
            return 2, 'chamber B over-pressure: venting', values
        if self._started and not self.finished and time.monotonic() - self._last_command_at > max(
                self.command_timeout_s, self.resend_timeout_s if self.mode == 'lockstep' else 0.0):
            return 1, 'valve commands stale' + (', valves in the safe state' if self.mode == 'realtime' else ''), values
        return 0, 'ok', values

    # --- commands ---------------------------------------------------------------------------------
    def _command_callback(self, valve: str) -> Callable[[bytes], None]:
        return lambda data: self._on_command(valve, *VALVE.unpack(data))

    def _on_command(self, valve: str, ns: int, command: Any) -> None:
        k = ns // self.period_ns
        now = time.monotonic()
        if self.mode == 'realtime':
            # a rig applies the newest command it has, whatever period it was computed for
            if k > self.latest_stamp[valve]:
                self.latest_stamp[valve] = k
                self.latest[valve] = command.voltage_v
                self.fresh[valve] = True
        else:
            self.commands[valve][k] = command.voltage_v
        self._last_command_at = now
        sent = self.published_at.pop(k, None) if valve == 'b' else None
        if sent is not None:
            self.latencies.add(now - sent)
        if self.mode != 'lockstep' or not self._started or self.finished:
            return
        if self.k in self.commands['a'] and self.k in self.commands['b']:
            u_a, u_b = self.commands['a'].pop(self.k), self.commands['b'].pop(self.k)
            self._status = 0
            self.plant.step(u_a, self._interlock(u_b), self.period_s)
            self._advance(1)

    def _advance(self, periods: int) -> None:
        """``periods`` have been integrated: publish the next sample, or finish."""
        before = self.k
        self.k += periods
        tenth = max(1, self.steps // 10)
        if self.k // tenth > before // tenth:
            self.get_logger().info(f'step {self.k}/{self.steps} ({self.k / self.steps:.0%})')
        if self.k >= self.steps:
            self._finish()
            return
        self._publish_step()

    def _stats(self) -> dict[str, Any]:
        wall = (time.monotonic() if not self.finished else self._finished_at) - self._started_at
        sim = self.k * self.period_s
        stats: dict[str, Any] = {
            'mode': self.mode, 'steps': self.steps, 'wall_time_s': wall,
            'real_time_factor': sim / wall if wall > 0 else None,
            'missing_commands': self.missing, 'safe_state_periods': self.safe_periods, 'overruns': self.overruns,
            'overpressure_periods': self.overpressure_periods, 'resends': self.resends,
            'latency_p50_ms': self.latencies.percentile_ms(50.0), 'latency_p99_ms': self.latencies.percentile_ms(99.0)}
        return stats

    def _finish(self) -> None:
        self.finished = True
        self._finished_at = time.monotonic()
        self.get_logger().info(f'finished: {self._stats()}')

    # --- the loop: lockstep re-sends and start-up, the real-time clock ------------------------------
    def next_deadline(self) -> float:
        """Monotonic time of the next thing the loop must do (the spin loop sleeps until then)."""
        if self.mode == 'realtime' and self._handshake_done and not self.finished:
            return self._t0 + (self.k + 1) * self.period_s
        return self._next_check

    def on_deadline(self) -> None:
        """Start-up and re-sends (every 50 ms), or one real-time period."""
        if self.finished:
            self._next_check = math.inf
            return
        if self.mode == 'realtime' and self._handshake_done:
            self._realtime_tick()
            return
        self._next_check = time.monotonic() + 0.05
        if not self._started:
            ready = (self.count_subscribers('rig/sample') >= self.expected_subscribers
                     and self.count_publishers('valve_a/command') >= 1
                     and self.count_publishers('valve_b/command') >= 1
                     and (self._recorder_ready or not self.wait_for_recorder))
            if ready:
                self._started = True
                self._started_at = time.monotonic()
                self._last_command_at = self._started_at
                self.get_logger().info(f'graph connected, running {self.steps} steps in {self.mode} mode')
                self._publish_step()
            return
        if self.mode == 'realtime' and self.fresh['a'] and self.fresh['b']:
            # real time starts only once step 0 has made the whole round (every node warm and matched)
            self._handshake_done = True
            self._started_at = self._t0 = time.monotonic() - self.period_s
            self.published_at.clear()
            self._realtime_tick()
        elif time.monotonic() - self._sent_at > self.resend_timeout_s:
            self.resends += 1
            self._resend()

    def _realtime_tick(self) -> None:
        """One wall-clock period: apply the newest commands (or the safe state), integrate, publish."""
        now = time.monotonic()
        # whole periods that have really passed since sample k (not past the end): more than one is an overrun
        periods = min(max(1, int((now - self._t0) / self.period_s) - self.k), self.steps - self.k)
        self._status = OVERRUN if periods > 1 else 0
        self.overruns += periods - 1
        if not (self.fresh['a'] and self.fresh['b']):
            self.missing += 1  # no new command since the last period: the old one is held
        self.fresh['a'] = self.fresh['b'] = False
        u_a, u_b = self.latest['a'], self.latest['b']
        if now - self._last_command_at > self.command_timeout_s:
            # never hold a stale command: both valves to the safe state until commands return
            u_a = u_b = self.safe_voltage_v
            self.safe_periods += periods
            self._status |= SAFE
        if len(self.published_at) > 200:
            for old in [s for s in self.published_at if s < self.k - 100]:
                del self.published_at[old]
        u_b = self._interlock(u_b)
        for _ in range(periods):
            self.plant.step(u_a, u_b, self.period_s)
        self._advance(periods)


def main(args: list[str] | None = None) -> int:
    return run_node(PlantNode, args)


if __name__ == '__main__':
    raise SystemExit(main())

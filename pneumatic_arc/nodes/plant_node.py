"""plant_node: the simulated rig (sim backend) behind the same topics a hardware bridge would use.

lockstep (default): publish step k (sensors, truth, /clock), wait for both valve commands stamped
k, integrate one period, publish k+1. A step without an answer is re-sent after
``resend_timeout_s`` (so a subscriber that matched late still gets it). realtime: integrate on
a wall-clock timer at the control rate with the latest commands held; late and missing
commands are counted.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

from pneumatic_arc_msgs.msg import CylinderState, ValveCommand
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import FluidPressure
from std_msgs.msg import Bool

from plant_sim import Plant
from pneumatic_arc.experiment import scenario as scenario_file
from pneumatic_arc.nodes.common import (
    COMMAND_QOS,
    READY_QOS,
    Diagnostics,
    LatencyHistogram,
    declare,
    run_node,
    sensor_qos,
    stamp,
    stamp_ns,
)


class PlantNode(Node):
    """Publishes the rig's sensors and steps the simulator on the valve commands."""

    def __init__(self) -> None:
        super().__init__('plant_node')
        qos = sensor_qos(self)
        path = declare(self, 'scenario_file', '', 'scenario YAML the plant is built from')
        seed = declare(self, 'seed', -1, 'noise seed; -1: the scenario\'s')
        self.mode = declare(self, 'mode', 'lockstep', 'lockstep | realtime')
        self.expected_subscribers = declare(self, 'expected_subscribers', 1,
                                            'subscribers of chamber_b/pressure to wait for before step 0')
        self.resend_timeout_s = declare(self, 'resend_timeout_s', 0.5, 'lockstep: re-send an unanswered step after')
        self.wait_for_recorder = declare(self, 'wait_for_recorder', False,
                                         'start only once the recorder reports every topic matched')
        self._recorder_ready = False
        self.command_timeout_s = declare(self, 'command_timeout_s', 0.05,
                                         'realtime: commands older than this put both valves in the safe state [s]')
        self.safe_voltage_v = declare(self, 'safe_voltage_v', 5.0, 'safe state of both valves (5 V: closed centre)')
        self.stats_file = declare(self, 'stats_file', '', 'write timing statistics (JSON) here at the end')
        self.max_pressure_b_pa = declare(self, 'max_pressure_b_pa', 8.0e5,
                                         'over-pressure limit: above it valve B vents chamber B [Pa abs]')
        self.overpressure_margin_pa = declare(self, 'overpressure_margin_pa', 20e3,
                                              'no charging of chamber B closer than this to the limit [Pa]')
        self.overpressure_periods = 0
        self._venting = False
        if self.mode not in ('lockstep', 'realtime'):
            raise ValueError(f"mode must be 'lockstep' or 'realtime', not {self.mode!r}.")
        self.scenario = scenario_file.load(path)
        sc = self.scenario
        p_d0, _ = sc.reference().sample(0.0)
        self.plant = Plant(sc.plant, seed=sc.seed if seed < 0 else seed, initial_pressure_b_pa=p_d0)
        self.period_ns = round(1e9 / sc.control_rate_hz)
        self.steps = sc.steps
        self.k = 0
        self.finished = False
        self.commands: dict[str, dict[int, float]] = {'a': {}, 'b': {}}
        self.held = (0.0, 5.0)
        self.latest = {'a': 0.0, 'b': 5.0}
        self.latest_stamp = {'a': -1, 'b': -1}
        self.fresh = {'a': False, 'b': False}
        self._handshake_done = False
        self.missing = 0
        self._sent_at = 0.0
        self._started = False
        self._cache: list[tuple[Any, Any]] = []
        self.published_at: dict[int, float] = {}
        self.latencies = LatencyHistogram()
        self.safe_periods = 0
        self._last_command_at = time.monotonic()
        self._started_at = 0.0
        self._last_measured_b = 0.0
        self.resends = 0
        Diagnostics(self, self._report)
        pub = self.create_publisher
        self.pub_pa = pub(FluidPressure, 'chamber_a/pressure', qos)
        self.pub_pb = pub(FluidPressure, 'chamber_b/pressure', qos)
        self.pub_ps = pub(FluidPressure, 'supply/pressure', qos)
        self.pub_pb_true = pub(FluidPressure, 'chamber_b/pressure_true', qos)
        self.pub_cyl = pub(CylinderState, 'cylinder/state', qos)
        self.pub_cyl_true = pub(CylinderState, 'cylinder/state_true', qos)
        self.pub_clock = pub(Clock, '/clock', qos)
        self.create_subscription(Bool, 'recorder/ready', self._on_recorder_ready, READY_QOS)
        self.create_subscription(ValveCommand, 'valve_a/command', lambda m: self._on_command('a', m), COMMAND_QOS)
        self.create_subscription(ValveCommand, 'valve_b/command', lambda m: self._on_command('b', m), COMMAND_QOS)
        self.create_timer(0.05 if self.mode == 'lockstep' else 1.0 / sc.control_rate_hz, self._on_timer)

    # --- publishing one step --------------------------------------------------------------
    def _publish_step(self) -> None:
        ns = self.k * self.period_ns
        m, truth = self.plant.measure(), self.plant.truth()
        self._last_measured_b = m.pressure_b_pa
        variance = self.scenario.plant.pressure_noise_std_pa ** 2
        header_stamp = stamp(ns)
        msgs = []
        for publisher, value, var in ((self.pub_pa, m.pressure_a_pa, variance), (self.pub_ps, m.supply_pressure_pa,
                                      variance), (self.pub_pb_true, truth.pressure_b_pa, 0.0),
                                      (self.pub_pb, m.pressure_b_pa, variance)):
            msg = FluidPressure(fluid_pressure=float(value), variance=var)
            msg.header.stamp = header_stamp
            msgs.append((publisher, msg))
        for publisher, x, v in ((self.pub_cyl, m.position_m, m.velocity_m_per_s),
                                (self.pub_cyl_true, truth.position_m, truth.velocity_m_per_s)):
            cyl = CylinderState(position_m=float(x), velocity_m_per_s=float(v))
            cyl.header.stamp = header_stamp
            msgs.append((publisher, cyl))
        msgs.append((self.pub_clock, Clock(clock=header_stamp)))
        self._cache = msgs
        self.published_at[self.k] = time.monotonic()
        self._resend()

    def _on_recorder_ready(self, msg: Bool) -> None:
        self._recorder_ready = bool(msg.data)

    def _interlock(self, command_b_v: float) -> float:
        """Over-pressure interlock on chamber B, on the measured pressure.

        Within ``overpressure_margin_pa`` below the limit, valve B may no longer charge (the command
        is held at the closed centre at most); above the limit it vents (0 V) until the pressure is
        20 kPa below it. The margin covers what the tube and the spool still deliver after the cut.
        """
        measured = self._last_measured_b
        if measured > self.max_pressure_b_pa:
            if not self._venting:
                self.get_logger().error(f'chamber B at {measured:.0f} Pa, above max_pressure_b_pa: venting')
            self._venting = True
        elif measured < self.max_pressure_b_pa - 20e3:
            self._venting = False
        if self._venting:
            self.overpressure_periods += 1
            return 0.0
        if measured > self.max_pressure_b_pa - self.overpressure_margin_pa and command_b_v > 5.0:
            self.overpressure_periods += 1
            return 5.0
        return command_b_v

    def _report(self) -> tuple[int, str, dict[str, str]]:
        values = {'step': str(self.k), 'steps': str(self.steps), 'missing_commands': str(self.missing),
                  'safe_state_periods': str(self.safe_periods), 'overpressure_periods': str(self.overpressure_periods),
                  'resends': str(self.resends)}
        if self._venting:
            return 2, 'chamber B over-pressure: venting', values
        if self._started and not self.finished and time.monotonic() - self._last_command_at > max(
                self.command_timeout_s, self.resend_timeout_s if self.mode == 'lockstep' else 0.0):
            return 1, 'valve commands stale' + (', valves in the safe state' if self.mode == 'realtime' else ''), values
        return 0, 'ok', values

    def _resend(self) -> None:
        for publisher, msg in self._cache:
            publisher.publish(msg)
        self._sent_at = time.monotonic()

    # --- lockstep -------------------------------------------------------------------------
    def _on_command(self, valve: str, msg: ValveCommand) -> None:
        k = stamp_ns(msg.header.stamp) // self.period_ns
        now = time.monotonic()
        if self.mode == 'realtime':
            # a rig applies the newest command it has, whatever period it was computed for
            if k > self.latest_stamp[valve]:
                self.latest_stamp[valve] = k
                self.latest[valve] = msg.voltage_v
                self.fresh[valve] = True
        else:
            self.commands[valve][k] = msg.voltage_v
        self._last_command_at = now
        sent = self.published_at.pop(k, None) if valve == 'b' else None
        if sent is not None:
            self.latencies.add(now - sent)
        if self.mode != 'lockstep' or not self._started or self.finished:
            return
        if self.k in self.commands['a'] and self.k in self.commands['b']:
            u_a, u_b = self.commands['a'].pop(self.k), self.commands['b'].pop(self.k)
            self.plant.step(u_a, self._interlock(u_b), self.scenario.period_s)
            self.k += 1
            if self.k % max(1, self.steps // 10) == 0:
                self.get_logger().info(f'step {self.k}/{self.steps} ({self.k / self.steps:.0%})')
            if self.k >= self.steps:
                self._finish()
                return
            self._publish_step()

    def _finish(self) -> None:
        self.finished = True
        wall = time.monotonic() - self._started_at
        stats = {'mode': self.mode, 'steps': self.steps, 'wall_time_s': wall,
                 'real_time_factor': self.steps * self.scenario.period_s / wall if wall > 0 else None,
                 'missing_commands': self.missing, 'safe_state_periods': self.safe_periods,
                 'overpressure_periods': self.overpressure_periods, 'resends': self.resends}
        if self.latencies.total:
            stats['latency_p50_ms'] = self.latencies.percentile_ms(50.0)
            stats['latency_p99_ms'] = self.latencies.percentile_ms(99.0)
        self.get_logger().info(f'finished: {json.dumps(stats)}')
        if self.stats_file:
            Path(self.stats_file).write_text(json.dumps(stats, indent=2) + '\n')

    def _on_timer(self) -> None:
        if self.finished:
            return
        if not self._started:
            ready = (self.count_subscribers('chamber_b/pressure') >= self.expected_subscribers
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
        if self.mode == 'lockstep' or not self._handshake_done:
            # real time starts only once step 0 has made the whole round (every node warm and matched)
            if self.mode == 'realtime' and self.fresh['a'] and self.fresh['b']:
                self._handshake_done = True
                self._started_at = time.monotonic()
                self.published_at.clear()
                self._realtime_tick()
            elif time.monotonic() - self._sent_at > self.resend_timeout_s:
                self.resends += 1
                self._resend()
            return
        self._realtime_tick()

    # --- real time ------------------------------------------------------------------------
    def _realtime_tick(self) -> None:
        """One wall-clock period: apply the newest commands (or the safe state), integrate, publish."""
        previous = self.k
        if not (self.fresh['a'] and self.fresh['b']):
            self.missing += 1  # no new command since the last period: the old one is held
        self.fresh = {'a': False, 'b': False}
        self.held = (self.latest['a'], self.latest['b'])
        if time.monotonic() - self._last_command_at > self.command_timeout_s:
            # never hold a stale command: both valves to the safe state until commands return
            self.held = (self.safe_voltage_v, self.safe_voltage_v)
            self.safe_periods += 1
        for old in [s for s in self.published_at if s < previous - 100]:
            del self.published_at[old]
        self.plant.step(self.held[0], self._interlock(self.held[1]), self.scenario.period_s)
        self.k += 1
        if self.k >= self.steps:
            self._finish()
            return
        self._publish_step()


def main(args: list[str] | None = None) -> int:
    return run_node(PlantNode, args)


if __name__ == '__main__':
    raise SystemExit(main())

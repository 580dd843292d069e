"""trajectory_node: chamber B's desired pressure (as a preview) and chamber A's open-loop motion.

Per period: estimator/pressures stamped k in (the motion's flow-model feedforward reads the
measured chamber pressures and position it carries, and the supply estimate), valve_a/command stamped k
out. The reference is not sent per period: every half ``preview_horizon_s`` the next horizon of
p_bd, dp_bd/dt and the desired position goes out as one reference/preview (transient local, so
a controller that joins late gets the newest), the first at start-up.
"""

from __future__ import annotations

import array
from pathlib import Path
from typing import Any

import numpy as np
from builtin_interfaces.msg import Duration
from pneumatic_arc_msgs.msg import PressureEstimates, ReferencePreview, ValveCommand
from rclpy.node import Node

from pneumatic_arc.control.area_map import AreaMap
from pneumatic_arc.control.chamber_model import ChamberModel
from pneumatic_arc.experiment import config as config_file
from pneumatic_arc.experiment import scenario as scenario_file
from pneumatic_arc.experiment.preview import make_preview
from pneumatic_arc.experiment.runner import make_motion
from pneumatic_arc.nodes.diagnostics import watch_inputs
from pneumatic_arc.nodes.inputs import StampedAnswers
from pneumatic_arc.nodes.loop import run_node
from pneumatic_arc.nodes.messages import ESTIMATES, VALVE, stamp
from pneumatic_arc.nodes.parameters import declare, declare_required
from pneumatic_arc.nodes.qos import PREVIEW_QOS, command_qos, sensor_qos
from pneumatic_arc.nodes.runtime import Runtime


class TrajectoryNode(Node):
    """Reference preview and open-loop motion for one scenario."""

    def __init__(self) -> None:
        super().__init__('trajectory_node')
        self.runtime = Runtime(self)
        qos = sensor_qos(self)
        path = declare_required(self, 'scenario_file', 'scenario YAML with reference and motion', example='FILE.yaml')
        area_map = declare(self, 'area_map_file', str(config_file.DEFAULT_AREA_MAP), 'valve A_e(u) map')
        flow_model = declare(self, 'flow_model_file', str(config_file.DEFAULT_FLOW_MODEL),
                             'polytropic factors a_in, a_out of Eq. (1)')
        horizon_s = declare(self, 'preview_horizon_s', 0.5, 'reference handed ahead per preview [s]')
        sc = scenario_file.load(path)
        if not 0.01 <= horizon_s <= 10.0:
            msg = f'trajectory_node: preview_horizon_s = {horizon_s} s is impossible: it must be in 0.01..10 s.'
            raise ValueError(msg)
        self.period_s = sc.period_s
        self.period_ns = round(1e9 / sc.control_rate_hz)
        self.steps = sc.steps
        self.points = max(2, round(horizon_s / sc.period_s))
        self.reference = sc.reference()
        self.motion = make_motion(sc, ChamberModel.from_plant(sc.plant), AreaMap.load(Path(area_map)),
                                  config_file.flow_model(Path(flow_model)))
        # every branch the motion takes in the session called once now, not first in the loop: the motion's
        # compiled flow model, first called when the carriage starts, took several periods' fresh commands
        for t in np.arange(0.0, sc.duration_s, 0.05):
            self.motion.command(float(t), sc.plant.supply_pressure_pa / 2.0, sc.plant.supply_pressure_pa / 2.0,
                                sc.plant.supply_pressure_pa, sc.plant.initial_position_m)
        self.pub_preview = self.create_publisher(ReferencePreview, 'reference/preview', PREVIEW_QOS)
        self.pub_valve = self.create_publisher(ValveCommand, 'valve_a/command', command_qos(self))
        self.io = StampedAnswers(('est',), self._on_step, after=self._after_step)
        self.rate = watch_inputs(self)
        self.create_subscription(PressureEstimates, 'estimator/pressures', self.io.callback('est', ESTIMATES), qos,
                                 raw=True)
        self.next_preview_step = 0
        self._publish_preview(0)

    def _publish_preview(self, first_step: int) -> None:
        """The reference from ``first_step`` on, one horizon long (the scenario's end at most)."""
        points = min(self.points, self.steps - first_step)
        if points <= 0:
            return
        p = make_preview(self.reference, self.motion, first_step, points, self.period_s, self.period_ns)
        msg = ReferencePreview(sample_period=Duration(sec=0, nanosec=self.period_ns))
        msg.header.stamp = stamp(p.start_ns)
        # array.array from the bytes: rclpy's setter and serialiser check and convert a numpy array element by
        # element (1.3 ms for a preview of 500 points here, against 0.07 ms)
        msg.pressure_pa, msg.rate_pa_per_s, msg.position_m = (
            array.array('d', a.tobytes()) for a in (p.pressure_pa, p.rate_pa_per_s, p.position_m))
        self.pub_preview.publish(msg)
        self.next_preview_step = first_step + max(1, points // 2)

    def _after_step(self, ns: int) -> None:
        """Once valve A's command for stamp ``ns`` is out: the next preview and /diagnostics, when due."""
        k = ns // self.period_ns
        if k >= self.next_preview_step:
            # half a horizon is still ahead of the controller: hand it the next one (after the command,
            # which the rig waits for: the preview is not needed for another half horizon)
            self._publish_preview(k + self.points // 2)
        self.rate.answered()

    def _on_step(self, ns: int, inputs: dict[str, Any]) -> list[tuple[Any, bytes]]:
        k = ns // self.period_ns
        est = inputs['est']
        u_a = self.motion.command(k * self.period_s, est.measured_pressure_a_pa, est.measured_pressure_b_pa,
                                  est.supply_pressure_pa, est.position_m)
        self.rate.tick(False)
        self.runtime.cpu.tick(k)
        return [(self.pub_valve, VALVE.pack(ns, u_a, False))]


def main(args: list[str] | None = None) -> int:
    return run_node(TrajectoryNode, args)


if __name__ == '__main__':
    raise SystemExit(main())

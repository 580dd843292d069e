"""open_loop_node: valve A's open loop (the scenario's motion, position never fed back).

Per period: estimator/pressures stamped k in (the flow law reads the measured chamber pressures
and position it carries, and the supply estimate), the motion reference at k, valve_a/command
stamped k out. The law is :mod:`pneumatic_arc.control.open_loop`; the motion reference
:mod:`pneumatic_arc.experiment.motion`, the one the trajectory node previews.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from pneumatic_arc_msgs.msg import PressureEstimates, ValveCommand
from rclpy.node import Node

from pneumatic_arc.control import period_inputs as pi
from pneumatic_arc.control import registry
from pneumatic_arc.control.area_map import AreaMap
from pneumatic_arc.control.chamber_model import ChamberModel
from pneumatic_arc.control.open_loop import OpenLoopController, OpenLoopParams
from pneumatic_arc.experiment import config as config_file
from pneumatic_arc.experiment import scenario as scenario_file
from pneumatic_arc.experiment.motion import check_controller, make_motion
from pneumatic_arc.nodes.diagnostics import watch_inputs
from pneumatic_arc.nodes.inputs import StampedAnswers, estimates_into
from pneumatic_arc.nodes.loop import run_node
from pneumatic_arc.nodes.messages import ESTIMATES, VALVE
from pneumatic_arc.nodes.parameters import DataclassParameters, declare, declare_required
from pneumatic_arc.nodes.qos import command_qos, sensor_qos
from pneumatic_arc.nodes.runtime import Runtime


class OpenLoopNode(Node):
    """Estimates stamped k in, valve A's open-loop command out."""

    def __init__(self) -> None:
        super().__init__('open_loop_node')
        self.runtime = Runtime(self)
        qos = sensor_qos(self)
        path = declare_required(self, 'scenario_file', 'scenario YAML with the motion', example='FILE.yaml')
        area_map = declare(self, 'area_map_file', str(config_file.DEFAULT_AREA_MAP), 'valve A_e(u) map')
        flow_model = declare(self, 'flow_model_file', str(config_file.DEFAULT_FLOW_MODEL),
                             'polytropic factors a_in, a_out of Eq. (1)')
        sc = scenario_file.load(path)
        check_controller(sc, registry.OPEN_LOOP)
        self.period_s, self.period_ns = sc.period_s, round(1e9 / sc.control_rate_hz)
        self.motion = make_motion(sc)
        self.params = DataclassParameters(self, OpenLoopParams(), on_change=lambda p: self.law.set_params(p))
        self.law = OpenLoopController(self.params.value, ChamberModel.from_plant(sc.plant),
                                      AreaMap.load(Path(area_map)), config_file.flow_model(Path(flow_model)))
        self.inputs = pi.empty()
        # every branch the law takes in the session called once now, not first in the loop: the compiled flow
        # law, first called when the carriage starts, took several periods' fresh commands
        half = sc.plant.supply_pressure_pa / 2.0
        for t in np.arange(0.0, sc.duration_s, 0.05):
            self.inputs[:pi.P_B] = half, half, sc.plant.supply_pressure_pa, sc.plant.initial_position_m, 0.0
            self.inputs[pi.P_S] = sc.plant.supply_pressure_pa
            self._reference_into(float(t))
            self.law.step(self.inputs)
        self.pub_valve = self.create_publisher(ValveCommand, 'valve_a/command', command_qos(self))
        self.io = StampedAnswers(('est',), self._on_step, after=lambda _ns: self.rate.answered())
        self.rate = watch_inputs(self)
        self.create_subscription(PressureEstimates, 'estimator/pressures', self.io.callback('est', ESTIMATES), qos,
                                 raw=True)

    def _reference_into(self, t: float) -> None:
        x_d, v_d, a_d, j_d, active = self.motion.sample(t)
        self.inputs[pi.X_D:pi.MOTION_ACTIVE + 1] = x_d, v_d, a_d, j_d, self.motion.voltage(t), float(active)

    def _on_step(self, ns: int, inputs: dict[str, Any]) -> list[tuple[Any, bytes]]:
        k = ns // self.period_ns
        estimates_into(self.inputs, inputs['est'])
        self._reference_into(k * self.period_s)
        u_a = self.law.step(self.inputs)
        self.rate.tick(False)
        self.runtime.cpu.tick(k)
        return [(self.pub_valve, VALVE.pack(ns, u_a, False))]


def main(args: list[str] | None = None) -> int:
    return run_node(OpenLoopNode, args)


if __name__ == '__main__':
    raise SystemExit(main())

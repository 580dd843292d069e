"""trajectory_node: chamber B's desired pressure and chamber A's open-loop motion command.

Per control period it needs chamber A and B pressures, the supply estimate and the cylinder
state stamped k; it answers with the reference p_bd, dp_bd/dt, the desired position and the
valve A command, all stamped k.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from pneumatic_arc_msgs.msg import CylinderState, PressureEstimate, PressureReference, ValveCommand
from rclpy.node import Node
from sensor_msgs.msg import FluidPressure

from pneumatic_arc.control.area_map import AreaMap
from pneumatic_arc.control.chamber_model import ChamberModel
from pneumatic_arc.experiment import config as config_file
from pneumatic_arc.experiment import scenario as scenario_file
from pneumatic_arc.experiment.runner import make_motion
from pneumatic_arc.nodes.common import (
    COMMAND_QOS,
    StampedAnswers,
    declare,
    run_node,
    sensor_qos,
    watch_inputs,
)


class TrajectoryNode(Node):
    """Reference and open-loop motion for one scenario."""

    def __init__(self) -> None:
        super().__init__('trajectory_node')
        qos = sensor_qos(self)
        path = declare(self, 'scenario_file', '', 'scenario YAML with reference and motion')
        area_map = declare(self, 'area_map_file', str(config_file.DEFAULT_AREA_MAP), 'valve A_e(u) map')
        flow_model = declare(self, 'flow_model_file', str(config_file.DEFAULT_FLOW_MODEL),
                             'polytropic factors a_in, a_out of Eq. (1)')
        sc = scenario_file.load(path)
        self.period_s = sc.period_s
        self.period_ns = round(1e9 / sc.control_rate_hz)
        self.reference = sc.reference()
        self.motion = make_motion(sc, ChamberModel.from_plant(sc.plant), AreaMap.load(Path(area_map)),
                                  config_file.flow_model(Path(flow_model)))
        self.pub_ref = self.create_publisher(PressureReference, 'chamber_b/pressure_reference', COMMAND_QOS)
        self.pub_pos = self.create_publisher(CylinderState, 'cylinder/position_reference', COMMAND_QOS)
        self.pub_valve = self.create_publisher(ValveCommand, 'valve_a/command', COMMAND_QOS)
        self.io = StampedAnswers(('pa', 'pb', 'ps', 'cyl'), self._on_step)
        self.rate = watch_inputs(self)
        for key, msg_type, topic in (('pa', FluidPressure, 'chamber_a/pressure'),
                                     ('pb', FluidPressure, 'chamber_b/pressure'),
                                     ('ps', PressureEstimate, 'supply/pressure_estimate'),
                                     ('cyl', CylinderState, 'cylinder/state')):
            self.create_subscription(msg_type, topic, self.io.callback(key), qos)

    def _on_step(self, ns: int, inputs: dict[str, Any]) -> list[tuple[Any, Any]]:
        t = (ns // self.period_ns) * self.period_s
        p_d, dp_d = self.reference.sample(t)
        u_a = self.motion.command(t, inputs['pa'].fluid_pressure, inputs['pb'].fluid_pressure,
                                  inputs['ps'].pressure_pa, inputs['cyl'].position_m)
        x_d = self.motion.desired_position(t)
        header = inputs['pb'].header
        ref = PressureReference(header=header, pressure_pa=p_d, rate_pa_per_s=dp_d)
        valve = ValveCommand(header=header, voltage_v=u_a, saturated=False)
        pos = CylinderState(header=header, position_m=float('nan') if x_d is None else x_d, velocity_m_per_s=0.0)
        self.rate.tick(False)
        return [(self.pub_ref, ref), (self.pub_valve, valve), (self.pub_pos, pos)]


def main(args: list[str] | None = None) -> int:
    return run_node(TrajectoryNode, args)


if __name__ == '__main__':
    raise SystemExit(main())

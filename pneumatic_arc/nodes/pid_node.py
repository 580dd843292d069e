"""pid_node: the PID comparator for chamber B, on the Kalman estimate or the raw pressure."""

from __future__ import annotations

from typing import Any

from pneumatic_arc_msgs.msg import PidState, PressureEstimate, PressureReference, ValveCommand
from rclpy.node import Node
from sensor_msgs.msg import FluidPressure

from pneumatic_arc.control.pid import PidController, PidParams
from pneumatic_arc.experiment import scenario as scenario_file
from pneumatic_arc.nodes.common import (
    COMMAND_QOS,
    DataclassParameters,
    StampedAnswers,
    declare,
    run_node,
    sensor_qos,
    watch_inputs,
)


class PidNode(Node):
    """Pressure and reference stamped k in; valve B command and PID terms out."""

    def __init__(self) -> None:
        super().__init__('pid_node')
        qos = sensor_qos(self)
        path = declare(self, 'scenario_file', '', 'scenario YAML (control period)')
        sc = scenario_file.load(path)
        self.params = DataclassParameters(self, PidParams(), read_only=('use_estimate',),
                                          on_change=lambda p: self.pid.set_params(p))
        self.pid = PidController(self.params.value, sc.period_s)
        self.pub_valve = self.create_publisher(ValveCommand, 'valve_b/command', COMMAND_QOS)
        self.pub_state = self.create_publisher(PidState, 'pid/state', COMMAND_QOS)
        self.io = StampedAnswers(('p', 'ref'), self._on_step)
        self.rate = watch_inputs(self)
        if self.params.value.use_estimate:
            self.create_subscription(PressureEstimate, 'chamber_b/pressure_estimate', self.io.callback('p'), qos)
        else:
            self.create_subscription(FluidPressure, 'chamber_b/pressure', self.io.callback('p'), qos)
        self.create_subscription(PressureReference, 'chamber_b/pressure_reference', self.io.callback('ref'),
                                 COMMAND_QOS)

    def _on_step(self, ns: int, inputs: dict[str, Any]) -> list[tuple[Any, Any]]:
        p = inputs['p']
        pressure = p.pressure_pa if isinstance(p, PressureEstimate) else p.fluid_pressure
        ref = inputs['ref']
        o = self.pid.step(pressure, ref.pressure_pa)
        valve = ValveCommand(header=ref.header, voltage_v=o.voltage_v, saturated=o.saturated)
        state = PidState(header=ref.header, error_pa=o.error_pa, p_term_v=o.p_term_v, i_term_v=o.i_term_v,
                         d_term_v=o.d_term_v, voltage_v=o.voltage_v, saturated=o.saturated)
        self.rate.tick(o.saturated)
        return [(self.pub_valve, valve), (self.pub_state, state)]


def main(args: list[str] | None = None) -> int:
    return run_node(PidNode, args)


if __name__ == '__main__':
    raise SystemExit(main())

"""pid_node: the PID comparator for chamber B, on the Kalman estimate or the raw pressure.

Per period: estimator/pressures (or rig/sample with ``use_estimate: false``) stamped k in, the
reference at k from the newest reference/preview, valve_b/command stamped k out, and the step's
terms into pid/state (ten steps a message, :mod:`pneumatic_arc.nodes.batches`).
"""

from __future__ import annotations

from typing import Any

from pneumatic_arc_msgs.msg import PidState, PressureEstimates, ReferencePreview, RigSample, ValveCommand
from rclpy.node import Node

from pneumatic_arc.control.pid import PidController, PidParams
from pneumatic_arc.experiment import scenario as scenario_file
from pneumatic_arc.nodes.batches import PointBatch
from pneumatic_arc.nodes.diagnostics import watch_inputs
from pneumatic_arc.nodes.inputs import PreviewInput, StampedAnswers
from pneumatic_arc.nodes.loop import run_node
from pneumatic_arc.nodes.messages import ESTIMATES, SAMPLE, VALVE
from pneumatic_arc.nodes.parameters import DataclassParameters, declare_required
from pneumatic_arc.nodes.qos import PREVIEW_QOS, STATE_QOS, command_qos, sensor_qos
from pneumatic_arc.nodes.runtime import Runtime


class PidNode(Node):
    """Pressure stamped k and the previewed reference in; valve B command and PID terms out."""

    def __init__(self) -> None:
        super().__init__('pid_node')
        self.runtime = Runtime(self)
        qos = sensor_qos(self)
        path = declare_required(self, 'scenario_file', 'scenario YAML (control period)', example='FILE.yaml')
        sc = scenario_file.load(path)
        self.period_ns = round(1e9 / sc.control_rate_hz)
        self.params = DataclassParameters(self, PidParams(), read_only=('use_estimate',),
                                          on_change=lambda p: self.pid.set_params(p))
        self.pid = PidController(self.params.value, sc.period_s)
        self.pub_valve = self.create_publisher(ValveCommand, 'valve_b/command', command_qos(self))
        self.pub_state = self.create_publisher(PidState, 'pid/state', STATE_QOS)
        # publish looked up at each batch: composed, IntraProcess.wire replaces it after start-up
        self.state = PointBatch('PidState', self.period_ns, lambda data: self.pub_state.publish(data),
                                last_ns=(sc.steps - 1) * self.period_ns)
        self.preview = PreviewInput()
        self.io = StampedAnswers(('p',), self._on_step, self.preview.covers, after=self._add_state)
        self._point: tuple[float | bool, ...] = ()
        self.rate = watch_inputs(self)
        if self.params.value.use_estimate:
            self.create_subscription(PressureEstimates, 'estimator/pressures', self.io.callback('p', ESTIMATES), qos,
                                     raw=True)
        else:
            self.create_subscription(RigSample, 'rig/sample', self.io.callback('p', SAMPLE), qos, raw=True)
        self.create_subscription(ReferencePreview, 'reference/preview', self.preview.callback(self.io), PREVIEW_QOS)

    def _on_step(self, ns: int, inputs: dict[str, Any]) -> list[tuple[Any, bytes]]:
        p = inputs['p']
        pressure = p.chamber_b_pressure_pa if self.params.value.use_estimate else p.pressure_b_pa
        p_d = self.preview.sample(ns)[0]
        o = self.pid.step(pressure, p_d)
        self.rate.tick(o.saturated)
        self.runtime.cpu.tick(ns // self.period_ns)
        self._point = (o.error_pa, o.p_term_v, o.i_term_v, o.d_term_v, o.voltage_v, o.saturated)
        return [(self.pub_valve, VALVE.pack(ns, o.voltage_v, o.saturated))]

    def _add_state(self, ns: int) -> None:
        """The step's state into its batch once the command is out (a full batch is then sent, off the
        command's path), and the node's /diagnostics if due."""
        self.state.add(ns, self._point)
        self.rate.answered()

    def destroy_node(self) -> None:
        self.state.flush()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node(PidNode, args)


if __name__ == '__main__':
    raise SystemExit(main())

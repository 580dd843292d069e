"""arc_node: the adaptive robust pressure controller of chamber B (seed Eq. 8-22, Fig. 3).

Per period: estimator/pressures stamped k in (with the sample's position and velocity), the reference
at k from the newest reference/preview, valve_b/command stamped k out, and the step's state into
arc/state (ten steps a message, :mod:`pneumatic_arc.nodes.batches`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from pneumatic_arc_msgs.msg import ArcState, PressureEstimates, ReferencePreview, ValveCommand
from rclpy.node import Node

from pneumatic_arc.control.arc import ArcController, ArcParams
from pneumatic_arc.control.area_map import AreaMap
from pneumatic_arc.control.chamber_model import ChamberModel
from pneumatic_arc.experiment import config as config_file
from pneumatic_arc.experiment import scenario as scenario_file
from pneumatic_arc.nodes.batches import PointBatch
from pneumatic_arc.nodes.diagnostics import watch_inputs
from pneumatic_arc.nodes.inputs import PreviewInput, StampedAnswers
from pneumatic_arc.nodes.loop import run_node
from pneumatic_arc.nodes.messages import ESTIMATES, VALVE
from pneumatic_arc.nodes.parameters import DataclassParameters, declare, declare_required
from pneumatic_arc.nodes.qos import PREVIEW_QOS, STATE_QOS, command_qos, sensor_qos
from pneumatic_arc.nodes.runtime import Runtime


class ArcNode(Node):
    """Estimates stamped k and the previewed reference in; valve B command and ARC state out."""

    def __init__(self) -> None:
        super().__init__('arc_node')
        self.runtime = Runtime(self)
        qos = sensor_qos(self)
        path = declare_required(self, 'scenario_file', 'scenario YAML (rig geometry and control period)',
                                example='FILE.yaml')
        area_map = declare(self, 'area_map_file', str(config_file.DEFAULT_AREA_MAP), 'valve A_e(u) map')
        flow_model = declare(self, 'flow_model_file', str(config_file.DEFAULT_FLOW_MODEL),
                             'polytropic factors a_in, a_out of Eq. (1)')
        sc = scenario_file.load(path)
        self.period_ns = round(1e9 / sc.control_rate_hz)
        self.period_s, self.last_step = sc.period_s, sc.steps - 1
        self.params = DataclassParameters(self, ArcParams(), read_only=('cq_initial',),
                                          on_change=lambda p: self.arc.set_params(p))
        self.arc = ArcController(self.params.value, ChamberModel.from_plant(sc.plant), AreaMap.load(Path(area_map)),
                                 config_file.flow_model(Path(flow_model)), sc.period_s)
        self.pub_valve = self.create_publisher(ValveCommand, 'valve_b/command', command_qos(self))
        self.pub_state = self.create_publisher(ArcState, 'arc/state', STATE_QOS)
        # publish looked up at each batch: composed, IntraProcess.wire replaces it after start-up
        self.state = PointBatch('ArcState', self.period_ns, lambda data: self.pub_state.publish(data),
                                last_ns=self.last_step * self.period_ns)
        self.preview = PreviewInput()
        self.io = StampedAnswers(('est',), self._on_step, self._covered, after=self._add_state)
        self._point: tuple[float | bool, ...] = ()
        self.rate = watch_inputs(self)
        self.create_subscription(PressureEstimates, 'estimator/pressures', self.io.callback('est', ESTIMATES), qos,
                                 raw=True)
        self.create_subscription(ReferencePreview, 'reference/preview', self.preview.callback(self.io), PREVIEW_QOS)

    def _lead(self, step: int) -> int:
        """The step whose reference rate the feed-forward of ``step`` takes (the spool lead)."""
        return self.arc.params.lead_step(step, self.period_s, self.last_step)

    def _covered(self, ns: int) -> bool:
        """A preview holds the reference at ``ns`` and at its lead: the answer is then the in-process run's,
        whenever the next preview comes (without the lead's point the feed-forward would fall back)."""
        return (self.preview.covers(ns)
                and self.preview.covers(self._lead(ns // self.period_ns) * self.period_ns, ahead=True))

    def _on_step(self, ns: int, inputs: dict[str, Any]) -> list[tuple[Any, bytes]]:
        est = inputs['est']
        p_d, dp_d = self.preview.sample(ns)[:2]
        step = ns // self.period_ns
        lead = self._lead(step)
        dp_ff = dp_d if lead == step else self.preview.rate_ahead(lead * self.period_ns, dp_d)
        o = self.arc.step(est.chamber_b_pressure_pa, est.supply_pressure_pa, est.position_m, est.velocity_m_per_s,
                          p_d, dp_ff)
        self.rate.tick(o.saturated)
        self.runtime.cpu.tick(ns // self.period_ns)
        self._point = (o.error_pa, o.q_md_kg_per_s, o.q_mda_kg_per_s, o.q_mds1_kg_per_s, o.q_mds2_kg_per_s,
                       o.d_p0_hat_pa_per_s, *o.cq_charging, *o.cq_discharging, o.effective_area_m2,
                       o.voltage_v, o.saturated)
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
    return run_node(ArcNode, args)


if __name__ == '__main__':
    raise SystemExit(main())

"""arc_node: the adaptive robust pressure controller of chamber B (seed Eq. 8-22, Fig. 3)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from pneumatic_arc_msgs.msg import ArcState, CylinderState, PressureEstimate, PressureReference, ValveCommand
from rclpy.node import Node

from pneumatic_arc.control.arc import ArcController, ArcParams
from pneumatic_arc.control.area_map import AreaMap
from pneumatic_arc.control.chamber_model import ChamberModel
from pneumatic_arc.experiment import config as config_file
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


class ArcNode(Node):
    """Estimates, reference and cylinder state stamped k in; valve B command and ARC state out."""

    def __init__(self) -> None:
        super().__init__('arc_node')
        qos = sensor_qos(self)
        path = declare(self, 'scenario_file', '', 'scenario YAML (rig geometry and control period)')
        area_map = declare(self, 'area_map_file', str(config_file.DEFAULT_AREA_MAP), 'valve A_e(u) map')
        flow_model = declare(self, 'flow_model_file', str(config_file.DEFAULT_FLOW_MODEL),
                             'polytropic factors a_in, a_out of Eq. (1)')
        sc = scenario_file.load(path)
        self.params = DataclassParameters(self, ArcParams(), read_only=('cq_initial',),
                                          on_change=lambda p: self.arc.set_params(p))
        self.arc = ArcController(self.params.value, ChamberModel.from_plant(sc.plant), AreaMap.load(Path(area_map)),
                                 config_file.flow_model(Path(flow_model)), sc.period_s)
        self.pub_valve = self.create_publisher(ValveCommand, 'valve_b/command', COMMAND_QOS)
        self.pub_state = self.create_publisher(ArcState, 'arc/state', COMMAND_QOS)
        self.io = StampedAnswers(('pb', 'ps', 'cyl', 'ref'), self._on_step)
        self.rate = watch_inputs(self)
        for key, msg_type, topic in (('pb', PressureEstimate, 'chamber_b/pressure_estimate'),
                                     ('ps', PressureEstimate, 'supply/pressure_estimate'),
                                     ('cyl', CylinderState, 'cylinder/state'),
                                     ('ref', PressureReference, 'chamber_b/pressure_reference')):
            self.create_subscription(msg_type, topic, self.io.callback(key), COMMAND_QOS if key == 'ref' else qos)

    def _on_step(self, ns: int, inputs: dict[str, Any]) -> list[tuple[Any, Any]]:
        ref, cyl = inputs['ref'], inputs['cyl']
        o = self.arc.step(inputs['pb'].pressure_pa, inputs['ps'].pressure_pa, cyl.position_m, cyl.velocity_m_per_s,
                          ref.pressure_pa, ref.rate_pa_per_s)
        header = ref.header
        valve = ValveCommand(header=header, voltage_v=o.voltage_v, saturated=o.saturated)
        state = ArcState(header=header, error_pa=o.error_pa, q_md_kg_per_s=o.q_md_kg_per_s,
                         q_mda_kg_per_s=o.q_mda_kg_per_s, q_mds1_kg_per_s=o.q_mds1_kg_per_s,
                         q_mds2_kg_per_s=o.q_mds2_kg_per_s, d_p0_hat_pa_per_s=o.d_p0_hat_pa_per_s,
                         cq_charging=list(o.cq_charging), cq_discharging=list(o.cq_discharging),
                         effective_area_m2=o.effective_area_m2, voltage_v=o.voltage_v, saturated=o.saturated)
        self.rate.tick(o.saturated)
        return [(self.pub_valve, valve), (self.pub_state, state)]


def main(args: list[str] | None = None) -> int:
    return run_node(ArcNode, args)


if __name__ == '__main__':
    raise SystemExit(main())

"""motion_arc_node, motion_pid_node: valve A's closed-loop controller, the carriage's motion.

Per period: estimator/pressures stamped k in (chamber A's and B's estimates, the carriage's, the
supply's), the motion reference at k from the newest reference/preview (x_d, v_d, a_d, jerk),
valve_a/command stamped k out, and the step's state into ``<controller>/state`` (ten steps a
message, :mod:`pneumatic_arc.nodes.batches`). The law is the registry's
(:mod:`pneumatic_arc.control.motion_arc`, :mod:`pneumatic_arc.control.motion_pid`): the node
only moves messages to the period's input vector and back. A reference that passes the software
end positions is clamped by the law and said here, a WARN a second at most.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from pneumatic_arc_msgs.msg import PressureEstimates, ReferencePreview, ValveCommand
from rclpy.node import Node

from pneumatic_arc.control import period_inputs as pi
from pneumatic_arc.control import registry
from pneumatic_arc.control.area_map import AreaMap
from pneumatic_arc.control.chamber_model import ChamberModel
from pneumatic_arc.experiment import config as config_file
from pneumatic_arc.experiment import scenario as scenario_file
from pneumatic_arc.experiment.motion import check_controller, make_motion
from pneumatic_arc.nodes.batches import PointBatch
from pneumatic_arc.nodes.diagnostics import watch_inputs
from pneumatic_arc.nodes.inputs import PreviewInput, StampedAnswers, estimates_into
from pneumatic_arc.nodes.loop import run_node
from pneumatic_arc.nodes.messages import ESTIMATES, VALVE
from pneumatic_arc.nodes.parameters import DataclassParameters, declare, declare_required
from pneumatic_arc.nodes.qos import PREVIEW_QOS, STATE_QOS, command_qos, sensor_qos
from pneumatic_arc.nodes.runtime import Runtime


class MotionNode(Node):
    """Estimates stamped k and the previewed motion in; valve A's command and the controller's state out."""

    def __init__(self, controller: str) -> None:
        spec = registry.spec(controller, 'a')
        super().__init__(spec.node)
        self.runtime = Runtime(self)
        qos = sensor_qos(self)
        path = declare_required(self, 'scenario_file', 'scenario YAML (rig geometry, control period, motion)',
                                example='FILE.yaml')
        area_map = declare(self, 'area_map_file', str(config_file.DEFAULT_AREA_MAP), 'valve A_e(u) map')
        flow_model = declare(self, 'flow_model_file', str(config_file.DEFAULT_FLOW_MODEL),
                             'polytropic factors a_in, a_out of Eq. (1)')
        sc = scenario_file.load(path)
        check_controller(sc, controller)
        self.period_ns = round(1e9 / sc.control_rate_hz)
        self.params = DataclassParameters(self, spec.params(), on_change=lambda p: self.law.set_params(p))
        context = registry.ControlContext(ChamberModel.from_plant(sc.plant), AreaMap.load(Path(area_map)),
                                          config_file.flow_model(Path(flow_model)), sc.period_s,
                                          make_motion(sc).limits_m)
        self.law = spec.build(self.params.value, context)
        self.slots = np.array(spec.state_slots, dtype=np.int64)
        self.inputs = pi.empty()
        self.clamped_periods = 0
        self.pub_valve = self.create_publisher(ValveCommand, 'valve_a/command', command_qos(self))
        self.pub_state = self.create_publisher(registry_message(spec), spec.state_topic.lstrip('/'), STATE_QOS)
        # publish looked up at each batch: composed, IntraProcess.wire replaces it after start-up
        self.state = PointBatch(spec.state_type, self.period_ns, lambda data: self.pub_state.publish(data),
                                last_ns=(sc.steps - 1) * self.period_ns)
        self.bools = self._bool_values(spec.state_type)
        self.preview = PreviewInput()
        self.io = StampedAnswers(('est',), self._on_step, self.preview.covers, after=self._add_state)
        self._point: tuple[float | bool, ...] = ()
        self.rate = watch_inputs(self)
        self.create_subscription(PressureEstimates, 'estimator/pressures', self.io.callback('est', ESTIMATES), qos,
                                 raw=True)
        self.create_subscription(ReferencePreview, 'reference/preview', self.preview.callback(self.io), PREVIEW_QOS)

    def _bool_values(self, state_type: str) -> set[int]:
        """Which values of a state point are the message's flags (bool arrays)."""
        from pneumatic_arc.cdr import msg_fields

        fields = msg_fields(f'pneumatic_arc_msgs/msg/{state_type}') or ()
        flags: set[int] = set()
        start = 0
        for (kind, _), width in zip(fields[2:], self.state.widths, strict=True):
            if kind.startswith('bool'):
                flags.update(range(start, start + width))
            start += width
        return flags

    def _on_step(self, ns: int, inputs: dict[str, Any]) -> list[tuple[Any, bytes]]:
        estimates_into(self.inputs, inputs['est'])
        _, _, x_d, v_d, a_d, j_d = self.preview.sample(ns)
        self.inputs[pi.X_D:pi.MOTION_ACTIVE + 1] = x_d, v_d, a_d, j_d, math.nan, 1.0
        out = self.law.step(self.inputs)
        u, saturated = float(out[0]), bool(out[1] > 0.5)
        values = out[self.slots].tolist()
        if values[-1] > 0.5:  # the reference was clamped to a software end position
            self.clamped_periods += 1
            self.get_logger().warning(f'the motion reference x_d = {x_d:.6g} m passes a software end position: '
                                      f'held at it ({self.clamped_periods} periods so far)', throttle_duration_sec=1.0)
        self._point = tuple(bool(v > 0.5) if i in self.bools else v for i, v in enumerate(values))
        self.rate.tick(saturated)
        self.runtime.cpu.tick(ns // self.period_ns)
        return [(self.pub_valve, VALVE.pack(ns, u, saturated))]

    def _add_state(self, ns: int) -> None:
        """The step's state into its batch once the command is out, and the node's /diagnostics if due."""
        self.state.add(ns, self._point)
        self.rate.answered()

    def destroy_node(self) -> None:
        self.state.flush()
        super().destroy_node()


def registry_message(spec: registry.ControllerSpec) -> Any:
    """The rclpy class of a controller's state message."""
    import pneumatic_arc_msgs.msg

    return getattr(pneumatic_arc_msgs.msg, spec.state_type)


class MotionArcNode(MotionNode):
    """The motion ARC (:mod:`pneumatic_arc.control.motion_arc`)."""

    def __init__(self) -> None:
        super().__init__('motion_arc')


class MotionPidNode(MotionNode):
    """The motion state controller (:mod:`pneumatic_arc.control.motion_pid`)."""

    def __init__(self) -> None:
        super().__init__('motion_pid')


def main_arc(args: list[str] | None = None) -> int:
    return run_node(MotionArcNode, args)


def main_pid(args: list[str] | None = None) -> int:
    return run_node(MotionPidNode, args)

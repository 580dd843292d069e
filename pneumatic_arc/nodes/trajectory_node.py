"""trajectory_node: the references, handed ahead as previews: chamber B's pressure and the motion's position.

It commands no valve (valve A's controller is a node of its own, :mod:`pneumatic_arc.control.registry`)
and answers no period. Every half ``preview_horizon_s`` the next horizon of p_bd, dp_bd/dt and the
desired position goes out as one reference/preview (transient local, so a controller that joins
late gets the newest), the first at start-up. How far the session has come it reads from the
estimator's stamps without being woken by them: estimator/pressures is a taken subscription
(:func:`~pneumatic_arc.nodes.inputs.taken_subscription`), looked at every :data:`LOOK_S`, and
the next preview goes out once half a horizon or less is left ahead of the newest stamp. A
period then costs this node nothing but a take.
"""

from __future__ import annotations

import array

from builtin_interfaces.msg import Duration
from pneumatic_arc_msgs.msg import PressureEstimates, ReferencePreview
from rclpy.node import Node

from pneumatic_arc.experiment import scenario as scenario_file
from pneumatic_arc.experiment.motion import make_motion
from pneumatic_arc.experiment.preview import make_preview
from pneumatic_arc.nodes.diagnostics import watch_inputs
from pneumatic_arc.nodes.inputs import give_back, take_raw, taken_subscription
from pneumatic_arc.nodes.loop import run_node
from pneumatic_arc.nodes.messages import header_stamp_ns, stamp, steady_clock
from pneumatic_arc.nodes.parameters import declare, declare_required
from pneumatic_arc.nodes.qos import PREVIEW_QOS, sensor_qos
from pneumatic_arc.nodes.runtime import Runtime

LOOK_S = 0.01
"""How often the node looks at how far the session has come [s of wall time, the steady clock] (a half
horizon is 0.25 s by default)."""


class TrajectoryNode(Node):
    """Reference previews for one scenario."""

    def __init__(self) -> None:
        super().__init__('trajectory_node')
        self.runtime = Runtime(self)
        qos = sensor_qos(self)
        path = declare_required(self, 'scenario_file', 'scenario YAML with reference and motion', example='FILE.yaml')
        horizon_s = declare(self, 'preview_horizon_s', 0.5, 'reference handed ahead per preview [s]')
        sc = scenario_file.load(path)
        if sc.reference_spec['type'] == 'stiffness':
            msg = (f'trajectory_node: {path}: a stiffness reference is worked out from the estimates each period, '
                   'which the in-process runner does (pneumatic-arc simulate); a session tracks a pressure reference.')
            raise ValueError(msg)
        if not 0.01 <= horizon_s <= 10.0:
            msg = f'trajectory_node: preview_horizon_s = {horizon_s} s is impossible: it must be in 0.01..10 s.'
            raise ValueError(msg)
        self.period_s = sc.period_s
        self.period_ns = round(1e9 / sc.control_rate_hz)
        self.steps = sc.steps
        self.points = max(2, round(horizon_s / sc.period_s))
        self.reference = sc.reference()
        self.motion = make_motion(sc)
        self.pub_preview = self.create_publisher(ReferencePreview, 'reference/preview', PREVIEW_QOS)
        self.rate = watch_inputs(self)
        self.last_ns = -1
        self.estimates = taken_subscription(self, PressureEstimates, 'estimator/pressures', qos)
        self.next_preview_step = 0
        self._publish_preview(0)
        self.create_timer(LOOK_S, self._look, clock=steady_clock())  # wall time: /clock may lag the estimates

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
        motion = (p.velocity_m_per_s, p.acceleration_m_per_s2, p.jerk_m_per_s3)
        assert all(a is not None for a in motion)
        (msg.pressure_pa, msg.rate_pa_per_s, msg.position_m, msg.velocity_m_per_s, msg.acceleration_m_per_s2,
         msg.jerk_m_per_s3) = (array.array('d', a.tobytes()) for a in (p.pressure_pa, p.rate_pa_per_s, p.position_m,
                                                                      *motion) if a is not None)
        self.pub_preview.publish(msg)
        self.next_preview_step = first_step + max(1, points // 2)

    def _look(self) -> None:
        """How far the session has come (the newest estimate's stamp): the next preview, and /diagnostics, when due."""
        for data in take_raw(self.estimates):
            ns = header_stamp_ns(data)
            if ns > self.last_ns:  # not a re-sent step
                self.last_ns = ns
                self.rate.tick(False)
                self.runtime.cpu.tick(ns // self.period_ns)
        k = self.last_ns // self.period_ns
        while k >= self.next_preview_step:
            # half a horizon or less is ahead of the controllers: the next one, where the last one ends
            first = self.next_preview_step + self.points // 2
            if first >= self.steps:
                self.next_preview_step = self.steps  # the scenario's end is covered
                break
            self._publish_preview(first)
        self.rate.answered()

    def destroy_node(self) -> None:
        give_back(self, [self.estimates])
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node(TrajectoryNode, args)


if __name__ == '__main__':
    raise SystemExit(main())

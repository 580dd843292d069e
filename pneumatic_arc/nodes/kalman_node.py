"""kalman_node: the seed's Kalman filter (Eq. 23-25) on chamber B and supply pressure."""

from __future__ import annotations

from collections.abc import Callable

from pneumatic_arc_msgs.msg import PressureEstimate
from rclpy.node import Node
from sensor_msgs.msg import FluidPressure

from pneumatic_arc.estimation.kalman import KalmanParams, PressureKalman
from pneumatic_arc.experiment import scenario as scenario_file
from pneumatic_arc.nodes.common import (
    DataclassParameters,
    Status,
    declare,
    run_node,
    sensor_qos,
    stamp_ns,
    watch_inputs,
)


class KalmanNode(Node):
    """One filter per pressure channel; each estimate carries its measurement's stamp."""

    def __init__(self) -> None:
        super().__init__('kalman_node')
        qos = sensor_qos(self)
        path = declare(self, 'scenario_file', '', 'scenario YAML (for the control period)')
        self.period_s = scenario_file.load(path).period_s
        self.params = DataclassParameters(self, KalmanParams(), on_change=self._on_params)
        self.filters: dict[str, PressureKalman] = {}
        self._innovation_sq = 0.0
        self.rate = watch_inputs(self, self._refine)
        self.last: dict[str, tuple[int, PressureEstimate]] = {}
        self.pubs = {name: self.create_publisher(PressureEstimate, f'{name}/pressure_estimate', qos)
                     for name in ('chamber_b', 'supply')}
        for name in self.pubs:
            self.create_subscription(FluidPressure, f'{name}/pressure', self._callback(name), qos)

    def _callback(self, name: str) -> Callable[[FluidPressure], None]:
        return lambda msg: self._on_pressure(name, msg)

    def _refine(self, steps: int, status: Status) -> Status:
        """The innovation's RMS over the report period beside the input rate."""
        level, message, values = status
        if steps:
            rms = (self._innovation_sq / steps) ** 0.5
            values['innovation_rms_pa'] = f'{rms:.1f}'
            # a healthy filter's innovation is about the sensor noise; far more means the model is off
            if level == 0 and rms > 10.0 * self.params.value.measurement_noise_pa:
                level, message = 1, f'innovation {rms:.0f} Pa RMS, far above the sensor noise'
        self._innovation_sq = 0.0
        return level, message, values

    def _on_params(self, params: KalmanParams) -> None:
        for f in self.filters.values():
            f.set_params(params)

    def _on_pressure(self, name: str, msg: FluidPressure) -> None:
        ns = stamp_ns(msg.header.stamp)
        last = self.last.get(name)
        if last is not None and ns <= last[0]:  # a re-sent step: answer as before
            self.pubs[name].publish(last[1])
            return
        kf = self.filters.get(name)
        if kf is None:
            kf = self.filters[name] = PressureKalman(self.period_s, self.params.value, msg.fluid_pressure)
        p, rate = kf.update(msg.fluid_pressure)
        out = PressureEstimate(pressure_pa=p, rate_pa_per_s=rate, covariance=list(kf.covariance),
                               innovation_pa=kf.innovation_pa)
        out.header.stamp = msg.header.stamp
        self.last[name] = (ns, out)
        if name == 'chamber_b':
            self.rate.tick()
            self._innovation_sq += kf.innovation_pa**2
        self.pubs[name].publish(out)


def main(args: list[str] | None = None) -> int:
    return run_node(KalmanNode, args)


if __name__ == '__main__':
    raise SystemExit(main())

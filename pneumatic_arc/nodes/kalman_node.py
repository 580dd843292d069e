"""kalman_node: the seed's Kalman filter (Eq. 23-25) on chamber B and supply pressure, chamber A's, the carriage's.

Per period: one rig/sample in, one estimator/pressures out (chamber B, the supply and chamber A,
the carriage's position, velocity and acceleration, and the sample's other readings as measured,
with the sample's stamp), both as raw CDR through their codecs (the cheap per-period path, see
pneumatic_arc.cdr). With ``model_input`` chamber B's filter predicts with the model's rate for the
valve B voltage the sample says the rig applied, with ``chamber_a_model_input`` chamber A's with
valve A's (pneumatic_arc.estimation.chamber_rate): no message more a period. The carriage's filter
is pneumatic_arc.estimation.carriage_kalman.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from pneumatic_arc_msgs.msg import PressureEstimates, RigSample
from rclpy.node import Node

from pneumatic_arc.control.area_map import AreaMap
from pneumatic_arc.control.chamber_model import ChamberModel
from pneumatic_arc.estimation.carriage_kalman import CarriageKalman
from pneumatic_arc.estimation.chamber_rate import ChamberRate
from pneumatic_arc.estimation.kalman import KalmanParams, PressureKalman
from pneumatic_arc.experiment import config as config_file
from pneumatic_arc.experiment import scenario as scenario_file
from pneumatic_arc.nodes.diagnostics import Status, watch_inputs
from pneumatic_arc.nodes.loop import run_node
from pneumatic_arc.nodes.messages import ESTIMATES, SAMPLE
from pneumatic_arc.nodes.parameters import DataclassParameters, declare, declare_required
from pneumatic_arc.nodes.qos import sensor_qos
from pneumatic_arc.nodes.runtime import Runtime


def _warn(level: int, message: str, said: str) -> tuple[int, str]:
    """The status raised to at least WARN with ``said`` added to its message (an OK's message replaced)."""
    return max(level, 1), said if level == 0 else f'{message}; {said}'


class KalmanNode(Node):
    """One filter per pressure channel; each estimate carries its sample's stamp."""

    def __init__(self) -> None:
        super().__init__('kalman_node')
        self.runtime = Runtime(self)
        qos = sensor_qos(self)
        path = declare_required(self, 'scenario_file', 'scenario YAML (for the control period)', example='FILE.yaml')
        sc = scenario_file.load(path)
        self.period_s = sc.period_s
        self.period_ns = round(1e9 / sc.control_rate_hz)
        self.params = DataclassParameters(self, KalmanParams(), read_only=('model_input',), on_change=self._on_params)
        self.rate_model: ChamberRate | None = None
        if self.params.value.model_input or self.params.value.chamber_a_model_input:
            area_map = declare(self, 'area_map_file', str(config_file.DEFAULT_AREA_MAP), 'valve A_e(u) map')
            flow_model = declare(self, 'flow_model_file', str(config_file.DEFAULT_FLOW_MODEL),
                                 'polytropic factors a_in, a_out of Eq. (1)')
            self.rate_model = ChamberRate(ChamberModel.from_plant(sc.plant), AreaMap.load(Path(area_map)),
                                          config_file.flow_model(Path(flow_model)))
            # load the compiled rates now: their first call, in the first period after the clock starts, took
            # several periods' fresh commands (docs/explanation/realtime.md)
            self.rate_model(5.0, sc.plant.supply_pressure_pa / 2.0, sc.plant.supply_pressure_pa, 0.0, 0.0)
            self.rate_model.chamber_a(5.0, sc.plant.supply_pressure_pa / 2.0, sc.plant.supply_pressure_pa, 0.0, 0.0)
        self._last_motion = (0.0, 0.0)
        """The last sample's position and velocity: the model's rate over the period after it needs them."""
        self.unmodelled_samples = 0
        """Samples that said no applied voltage while the filter is driven by the model (predicted without it)."""
        self._unmodelled_reported = 0
        self.filters: tuple[PressureKalman, PressureKalman, PressureKalman] | None = None
        """Chamber B's, the supply's and chamber A's, from the first sample on."""
        self.carriage: CarriageKalman | None = None
        self._innovation_sq = 0.0
        self.rejected_readings = [0, 0]
        """Readings skipped as implausible (chamber B, supply) since start."""
        self._rejected_reported = 0
        self.rate = watch_inputs(self, self._refine)
        self.last_ns = -1
        self.out = b''
        self.pub = self.create_publisher(PressureEstimates, 'estimator/pressures', qos)
        self.create_subscription(RigSample, 'rig/sample', self._on_sample, qos, raw=True)

    def _refine(self, steps: int, status: Status) -> Status:
        """The innovation's RMS over the report period beside the input rate; WARN for readings rejected."""
        level, message, values = status
        values['rejected_readings_b'], values['rejected_readings_supply'] = map(str, self.rejected_readings)
        values['model_input'] = str(self.rate_model is not None).lower()
        if self.unmodelled_samples > self._unmodelled_reported:
            said = (f'{self.unmodelled_samples - self._unmodelled_reported} samples without a valve voltage applied: '
                    'the filter driven by the model predicted without it (does the rig report it?)')
            level, message = _warn(level, message, said)
            self._unmodelled_reported = self.unmodelled_samples
        values['unmodelled_samples'] = str(self.unmodelled_samples)
        total = sum(self.rejected_readings)
        if total > self._rejected_reported:
            said = (f'{total - self._rejected_reported} implausible pressure readings rejected (not finite or '
                    'outside plausible_min_pa..plausible_max_pa): a sensor fault?')
            level, message = _warn(level, message, said)
        self._rejected_reported = total
        if steps:
            rms = (self._innovation_sq / steps) ** 0.5
            values['innovation_rms_pa'] = f'{rms:.1f}'
            # a healthy filter's innovation is about the sensor noise; far more means the model is off
            if level == 0 and rms > 10.0 * self.params.value.measurement_noise_pa:
                level, message = 1, f'innovation {rms:.0f} Pa RMS, far above the sensor noise'
        self._innovation_sq = 0.0
        return level, message, values

    def _on_params(self, params: KalmanParams) -> None:
        if self.filters is not None:
            self.filters[0].set_params(params)
            self.filters[1].set_params(params)
            self.filters[2].set_params(params.chamber_a())
        if self.carriage is not None:
            self.carriage.set_noise(params.position_noise_m, params.velocity_noise_m_per_s, params.jerk_noise_m_per_s3)

    def _on_sample(self, data: bytes) -> None:
        ns, sample = SAMPLE.unpack(data)
        if ns <= self.last_ns:  # a re-sent step: answer as before
            if ns == self.last_ns:
                self.pub.publish(self.out)
            return
        model_rate = model_rate_a = 0.0
        p = self.params.value
        if self.filters is None:
            self.filters = (PressureKalman(self.period_s, p, sample.pressure_b_pa),
                            PressureKalman(self.period_s, p, sample.supply_pressure_pa),
                            PressureKalman(self.period_s, p.chamber_a(), sample.pressure_a_pa))
            self.carriage = CarriageKalman(self.period_s, p.position_noise_m, p.velocity_noise_m_per_s,
                                           p.jerk_noise_m_per_s3, sample.position_m, sample.velocity_m_per_s)
        elif self.rate_model is not None:  # over the period that just ended, from the estimates at its start
            applied = (sample.valve_b_applied_v if p.model_input else 0.0,
                       sample.valve_a_applied_v if p.chamber_a_model_input else 0.0)
            if not all(math.isfinite(v) for v in applied):
                if not self.unmodelled_samples:
                    self.get_logger().warning('a filter is driven by the model, but the rig reports no valve voltage '
                                              'applied: it predicts without the model while it does not')
                self.unmodelled_samples += 1
            if p.model_input:
                model_rate = self.rate_model(sample.valve_b_applied_v, self.filters[0].pressure_pa,
                                             self.filters[1].pressure_pa, *self._last_motion)
            if p.chamber_a_model_input:
                model_rate_a = self.rate_model.chamber_a(sample.valve_a_applied_v, self.filters[2].pressure_pa,
                                                         self.filters[1].pressure_pa, *self._last_motion)
        self._last_motion = (sample.position_m, sample.velocity_m_per_s)
        values: list[Any] = []
        rejected = 0
        for bit, (kf, reading, rate) in enumerate(((self.filters[0], sample.pressure_b_pa, model_rate),
                                                   (self.filters[1], sample.supply_pressure_pa, 0.0))):
            values += (*kf.update(reading, rate), kf.p00, kf.p01, kf.p01, kf.p11, kf.innovation_pa)
            if kf.rejected:
                rejected |= 1 << bit
                self.rejected_readings[bit] += 1
        kf_a = self.filters[2]
        chamber_a = (*kf_a.update(sample.pressure_a_pa, model_rate_a), kf_a.p00, kf_a.p01, kf_a.p01, kf_a.p11,
                     kf_a.innovation_pa)
        assert self.carriage is not None
        carriage = self.carriage.update(sample.position_m, sample.velocity_m_per_s)
        # the sample's other readings go on with the estimates: the controllers then answer one message a period
        # (docs/graph.md, "What one period costs")
        self.out = ESTIMATES.pack(ns, *values, rejected, sample.pressure_a_pa, sample.pressure_b_pa, sample.position_m,
                                  sample.velocity_m_per_s, *chamber_a, *carriage)
        self.last_ns = ns
        self.rate.tick()
        self._innovation_sq += self.filters[0].innovation_pa ** 2
        self.runtime.cpu.tick(ns // self.period_ns)
        self.pub.publish(self.out)
        self.rate.answered()  # the estimates are out: /diagnostics now, if due


def main(args: list[str] | None = None) -> int:
    return run_node(KalmanNode, args)


if __name__ == '__main__':
    raise SystemExit(main())

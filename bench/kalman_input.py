"""`make kalman-input`: issue 12 item 5 measured, a Kalman filter driven by the model's dp/dt.

The shipped filter (Eq. 23-25) models chamber B's pressure as a random walk of its rate. This
experiment gives the filter the rate the controller's own model predicts from the command it
just sent, so it need not lag to follow a transient:

.. math::

    f(k) = \\frac{R T_s}{V_b}\\left(\\alpha_{in} A_{in}(u) C_m p_s/\\sqrt{T_s}
           - \\alpha_{out} A_{out}(u) C_m p_b/\\sqrt{T_s}\\right) + \\alpha \\frac{p_b A_b \\dot x}{V_b}

(Eq. 1-2 with the shipped valve map and C_q = 1), and the filter runs on x = [p, d], the model's
rate error d a random walk: p(k) = p(k-1) + T (f(k-1) + d(k-1)) + w_p, d(k) = d(k-1) + T w_d.
Its rate estimate is f + d. ``process_noise_pa_per_s2`` is the std of w_d; ``--white`` adds a
white w_p per period [Pa]. Both controllers keep the gains this was measured with (the files shipped
then, ``config/experiments/family_cost/``; the 'shipped' rows are those files), the reference scenarios
their seed: the table prints the true max / mean error [kPa] and TV(u) [V/s] for the shipped
filter and for the model-driven one on a grid. It also prints how well f predicts the true rate.

This is a measurement, not a feature: no node uses the model-driven filter (README, issue 12).
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import numpy as np

from plant_sim.plant import Plant
from pneumatic_arc.control.arc import ArcController, ArcParams
from pneumatic_arc.control.area_map import AreaMap
from pneumatic_arc.control.chamber_model import ChamberModel
from pneumatic_arc.control.flow_model import FlowModelParams, path_gain
from pneumatic_arc.control.pid import PidController, PidParams
from pneumatic_arc.estimation import kalman
from pneumatic_arc.estimation.kalman import KalmanParams, PressureKalman
from pneumatic_arc.evaluation.metrics import error_metrics, total_variation_per_s
from pneumatic_arc.experiment import config as config_file
from pneumatic_arc.experiment import scenario as scenario_file
from pneumatic_arc.experiment.runner import ControllerKind, controller_params, make_motion

ROOT = Path(__file__).resolve().parents[1]


def model_rate(u_b_v: float, p_b: float, p_s: float, x: float, v: float, chamber: ChamberModel, amap: AreaMap,
               m: FlowModelParams) -> float:
    """dp_b/dt [Pa/s] the controller's model gives for valve B at ``u_b_v`` (module docstring)."""
    volume = chamber.volume_b_m3(x)
    rt = m.gas_constant_j_per_kg_k * chamber.supply_temperature_k
    g_in, _ = path_gain(p_s, p_b, chamber.supply_temperature_k, m)
    g_out, _ = path_gain(p_b, chamber.ambient_pressure_pa, chamber.supply_temperature_k, m)
    a_in, a_out = amap.areas(u_b_v)
    q = m.alpha_in * a_in * g_in - m.alpha_out * a_out * g_out
    return rt / volume * q + m.alpha * p_b * chamber.piston_area_m2 * v / volume


class ModelInputKalman(PressureKalman):
    """Eq. (25) on x = [p, d] with the model's rate f as a known input (module docstring)."""

    def __init__(self, period_s: float, params: KalmanParams, initial_pressure_pa: float, white_pa: float) -> None:
        self.white_pa = white_pa
        super().__init__(period_s, params, initial_pressure_pa)
        self.model_error_pa_per_s = 0.0

    def set_params(self, params: KalmanParams) -> None:
        super().set_params(params)
        self.constants[kalman.C_Q00] += self.white_pa**2

    def update_with_input(self, measured_pa: float, model_rate_pa_per_s: float) -> tuple[float, float]:
        """One step; ``model_rate_pa_per_s`` is f of the period that just ended. Returns (p, f + d)."""
        t, c, x = self.period_s, self.constants, self.state
        # x(k|k-1) = A x(k-1) + [T f, 0]
        p_pred = self.pressure_pa + t * (model_rate_pa_per_s + self.model_error_pa_per_s)
        # P(k|k-1) = A P A^T + Q
        p00 = self.p00 + 2.0 * t * self.p01 + t * t * self.p11 + c[kalman.C_Q00]
        p01 = self.p01 + t * self.p11 + c[kalman.C_Q01]
        p11 = self.p11 + c[kalman.C_Q11]
        s = p00 + c[kalman.C_R]
        k0, k1 = p00 / s, p01 / s
        innovation = measured_pa - p_pred
        x[kalman.S_P] = p_pred + k0 * innovation
        self.model_error_pa_per_s += k1 * innovation
        x[kalman.S_P00], x[kalman.S_P01], x[kalman.S_P11] = (1.0 - k0) * p00, (1.0 - k0) * p01, p11 - k1 * p01
        x[kalman.S_RATE] = model_rate_pa_per_s + self.model_error_pa_per_s
        return self.pressure_pa, self.rate_pa_per_s


def run(sc: scenario_file.Scenario, kind: ControllerKind, filter_noise: tuple[float, float] | None) -> dict[str, float]:
    """The runner's loop (pneumatic_arc/experiment/runner.py) with chamber B's filter swapped when
    ``filter_noise`` = (std of w_d [Pa/s^2], std of w_p [Pa]) is given; the true errors, TV and
    the model's rate error."""
    cfg = config_file.load(ROOT / 'config' / 'experiments' / 'family_cost' / f'{kind}.yaml')
    amap, flow = AreaMap.load(config_file.DEFAULT_AREA_MAP), config_file.flow_model()
    params = controller_params(kind, sc, cfg)
    period, reference, n = sc.period_s, sc.reference(), sc.steps
    plant = Plant(sc.plant, seed=sc.seed, initial_pressure_b_pa=reference.sample(0.0)[0])
    chamber = ChamberModel.from_plant(sc.plant)
    motion = make_motion(sc, chamber, amap, flow)
    meas = plant.measure()
    kal = PressureKalman(period, cfg.kalman, meas.pressure_b_pa) if filter_noise is None else ModelInputKalman(
        period, dataclasses.replace(cfg.kalman, process_noise_pa_per_s2=filter_noise[0]), meas.pressure_b_pa,
        filter_noise[1])
    kal_s = PressureKalman(period, cfg.kalman, meas.supply_pressure_pa)
    arc = ArcController(params, chamber, amap, flow, period) if isinstance(params, ArcParams) else None
    pid = PidController(params, period) if isinstance(params, PidParams) else None
    time_s, error, u, f, true_p = (np.empty(n) for _ in range(5))
    rate = 0.0
    for k in range(n):
        t = k * period
        if k:
            meas = plant.measure()
        true_p[k] = plant.truth().pressure_b_pa
        if isinstance(kal, ModelInputKalman):
            p_b, _ = kal.update_with_input(meas.pressure_b_pa, rate)
        else:
            p_b, _ = kal.update(meas.pressure_b_pa)
        p_s, _ = kal_s.update(meas.supply_pressure_pa)
        p_d, dp_d = reference.sample(t)
        u_a = motion.command(t, meas.pressure_a_pa, meas.pressure_b_pa, p_s, meas.position_m)
        if arc is not None:
            lead = arc.params.lead_step(k, period, n - 1)
            dp_ff = dp_d if lead == k else reference.sample(lead * period)[1]
            u_b = arc.step(p_b, p_s, meas.position_m, meas.velocity_m_per_s, p_d, dp_ff).voltage_v
        else:
            assert pid is not None
            u_b = pid.step(p_b if pid.params.use_estimate else meas.pressure_b_pa, p_d).voltage_v
        rate = model_rate(u_b, p_b, p_s, meas.position_m, meas.velocity_m_per_s, chamber, amap, flow)
        time_s[k], error[k], u[k], f[k] = t, true_p[k] - p_d, u_b, rate
        plant.step(u_a, u_b, period)
    m = error_metrics(time_s, error, start_s=sc.metrics_start_s, steady=False)
    true_rate = np.diff(np.append(true_p, plant.truth().pressure_b_pa)) / period
    return {'max_kpa': m.max_abs_error_pa / 1e3, 'mean_kpa': m.mean_abs_error_pa / 1e3,
            'tv': total_variation_per_s(time_s, u, start_s=sc.metrics_start_s),
            'rate_rms': float(np.std(true_rate)), 'rate_error_rms': float(np.sqrt(np.mean((true_rate - f) ** 2))),
            'rate_error_step': float(np.std(np.diff(true_rate - f)) / period)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--rate-noise', type=float, nargs='+', default=[1e5, 1e6, 1e7],
                        help='std of w_d [Pa/s^2] to try')
    parser.add_argument('--white', type=float, nargs='+', default=[0.0, 50.0, 200.0],
                        help='std of w_p per period [Pa] to try')
    args = parser.parse_args()
    print('| scenario | controller | filter | true max [kPa] | true mean [kPa] | TV(u) [V/s] |')
    print('|---|---|---|---|---|---|')
    notes: list[str] = []
    for name in ('step_moving', 'sine_moving'):
        sc = scenario_file.load(ROOT / 'config' / 'scenarios' / f'{name}.yaml')
        kinds: tuple[ControllerKind, ...] = ('arc', 'pid')
        for kind in kinds:
            base = run(sc, kind, None)
            print(f"| {name} | {kind.upper()} | shipped (Eq. 23-25) | {base['max_kpa']:.3f} | {base['mean_kpa']:.3f} | "
                  f"{base['tv']:.2f} |", flush=True)
            for white in args.white:
                for q in args.rate_noise:
                    r = run(sc, kind, (q, white))
                    print(f"| {name} | {kind.upper()} | model input, w_d {q:.0e}, w_p {white:g} Pa | "
                          f"{r['max_kpa']:.3f} | {r['mean_kpa']:.3f} | {r['tv']:.2f} |", flush=True)
            if kind == 'arc':
                notes.append(f"{name}, ARC, shipped filter: true dp_b/dt rms {base['rate_rms'] / 1e3:.1f} kPa/s; the "
                             f"model's rate error rms {base['rate_error_rms'] / 1e3:.1f} kPa/s, its change per period "
                             f"{base['rate_error_step'] / 1e6:.2f} MPa/s^2 (rms)")
    print()
    print('\n'.join(notes))


if __name__ == '__main__':
    main()

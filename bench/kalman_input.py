"""`make kalman-input`: chamber B's Kalman filter driven by the model, measured.

The shipped filter (Eq. 23-25) models chamber B's pressure as a random walk of its rate. Driven by
the model (``KalmanParams.model_input``, :mod:`pneumatic_arc.estimation.kalman`), it predicts with
the rate f the controller's model gives for the valve voltage the rig applied over the last period
(Eq. 1-2, the shipped valve map, C_q = 1: :mod:`pneumatic_arc.estimation.chamber_rate`), and its
random walk is the model's rate error d. ``process_noise_pa_per_s2`` is then the std of d's
derivative.

For both controllers, each with its shipped file (``--config-dir`` for others), on the reference
scenarios at their seed, in process: the filter as the file has it, then the model-driven filter
at the file's other gains over a grid of process noise. It prints the true max / mean error
[kPa] and TV(u) [V/s], and how well f predicts the true rate over the run (rms of the true rate,
of its error, and of that error's change per period).
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import numpy as np

from pneumatic_arc.control.area_map import AreaMap
from pneumatic_arc.control.chamber_model import ChamberModel
from pneumatic_arc.estimation.chamber_rate import ChamberRate
from pneumatic_arc.evaluation.metrics import error_metrics, total_variation_per_s
from pneumatic_arc.experiment import config as config_file
from pneumatic_arc.experiment import runner
from pneumatic_arc.experiment import scenario as scenario_file

ROOT = Path(__file__).resolve().parents[1]


def model_rates(sc: scenario_file.Scenario, data: dict[str, np.ndarray]) -> np.ndarray:
    """f over each period k -> k+1 from the run's table: valve B's voltage of period k, the estimates
    and the measured motion at its start (what the model-driven filter is told at k + 1)."""
    rate = ChamberRate(ChamberModel.from_plant(sc.plant), AreaMap.load(config_file.DEFAULT_AREA_MAP),
                       config_file.flow_model())
    columns = ('u_b_v', 'p_b_estimate_pa', 'p_s_estimate_pa', 'x_measured_m', 'v_measured_m_per_s')
    return np.array([rate(*row) for row in zip(*(data[c] for c in columns), strict=True)])


def measure(sc: scenario_file.Scenario, kind: str, cfg: config_file.ControllerConfig) -> dict[str, float]:
    """The true errors and TV of one run, and the model's rate error over it."""
    r = runner.run(sc, kind, config=cfg)
    d = r.data
    m = error_metrics(d['time_s'], d['p_b_true_pa'] - d['p_b_desired_pa'], start_s=sc.metrics_start_s, steady=False)
    true_rate = np.diff(d['p_b_true_pa']) / sc.period_s
    error = true_rate - model_rates(sc, d)[:-1]
    return {'max_kpa': m.max_abs_error_pa / 1e3, 'mean_kpa': m.mean_abs_error_pa / 1e3,
            'tv': total_variation_per_s(d['time_s'], d['u_b_v'], start_s=sc.metrics_start_s),
            'rate_rms': float(np.std(true_rate)), 'rate_error_rms': float(np.sqrt(np.mean(error**2))),
            'rate_error_step': float(np.std(np.diff(error)) / sc.period_s)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--process-noise', type=float, nargs='+', default=[1e6, 3e6, 1e7, 3e7],
                        help="std of the model's rate error's derivative [Pa/s^2] to try")
    parser.add_argument('--config-dir', type=Path, default=ROOT / 'config',
                        help='the directory of arc.yaml and pid.yaml (default: the shipped files)')
    args = parser.parse_args()
    print('| scenario | controller | filter | true max [kPa] | true mean [kPa] | TV(u) [V/s] |')
    print('|---|---|---|---|---|---|')
    notes: list[str] = []
    for name in ('step_moving', 'sine_moving'):
        sc = scenario_file.load(ROOT / 'config' / 'scenarios' / f'{name}.yaml')
        for kind in ('arc', 'pid'):
            cfg = config_file.load(args.config_dir / f'{kind}.yaml')
            k = cfg.kalman
            label = (f"driven by the model, w {k.process_noise_pa_per_s2:.3g} (the file's)" if k.model_input
                     else f"Eq. 23-25, w {k.process_noise_pa_per_s2:.3g} (the file's)")
            base = measure(sc, kind, cfg)
            print(f"| {name} | {kind.upper()} | {label} | {base['max_kpa']:.3f} | {base['mean_kpa']:.3f} | "
                  f"{base['tv']:.2f} |", flush=True)
            for q in args.process_noise:
                driven = dataclasses.replace(cfg, kalman=dataclasses.replace(k, model_input=True,
                                                                             process_noise_pa_per_s2=q))
                r = measure(sc, kind, driven)
                print(f"| {name} | {kind.upper()} | driven by the model, w {q:.0e} | {r['max_kpa']:.3f} | "
                      f"{r['mean_kpa']:.3f} | {r['tv']:.2f} |", flush=True)
            notes.append(f"{name}, {kind.upper()}, the file's filter: true dp_b/dt rms {base['rate_rms'] / 1e3:.1f} "
                         f"kPa/s; the model's rate error rms {base['rate_error_rms'] / 1e3:.1f} kPa/s, its change "
                         f"per period {base['rate_error_step'] / 1e6:.2f} MPa/s^2 (rms)")
    print()
    print('\n'.join(notes))


if __name__ == '__main__':
    main()

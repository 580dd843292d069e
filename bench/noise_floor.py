"""`make noise-floor`: where the true mean error on the reference scenarios comes from.

Written up in docs/explanation/noise_and_peaks.md.

Both controllers with their shipped files, in process, each reference scenario on its own seed,
on its own plant and on copies of it with one cause taken away at a time: the spool's play (and
with it the controller's inverse of it), the sensor noise (pressure and position), both, and the
position noise alone kept off. True max / mean [kPa] and TV(u) [V/s] for each.

Then ARC's loop linearised at rest, where it is linear inside the boundary layer
(:meth:`ArcParams.noise_bandwidth_hz`, docs/equations.md): with
k = k_p + k_s1 / eta and the adaptation d/dt d_p0_hat = Gamma_1 e_p of Eq. (16), the error obeys
e' = -k e - (d_p0 - d_p0_hat) (Gamma_1 times ``gamma_d_small_error_ratio`` for errors well inside
``gamma_d_error_scale_pa``, as the noise's are), so the true pressure follows the measured noise n through

    T(s) = (k s + Gamma_1) / (s^2 + k s + Gamma_1),

and white noise of std sigma sampled every T_s (one-sided density 2 sigma^2 T_s) gives a true error
of variance 2 sigma^2 T_s B with the noise bandwidth B = integral_0^inf |T(j 2 pi f)|^2 df
= (k^2 + Gamma_1) / (4 k) [Hz]: k/4 from the feedback, Gamma_1 / (4 k) from the adaptation.
The prediction (mean |e| = sqrt(2/pi) std for a Gaussian error) is set beside the run on the
plant with noise and without play. Last, the share of the true error's power in frequency bands
while the step is held (2-4 s) on that plant; ``--plot FILE`` draws its spectrum for both
controllers, with noise and without.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np

from plant_sim.param_spec import with_overrides
from pneumatic_arc.evaluation.metrics import true_figures
from pneumatic_arc.experiment import config as config_file
from pneumatic_arc.experiment import runner, tuning
from pneumatic_arc.experiment import scenario as scenario_file
from pneumatic_arc.experiment.scenario import Scenario

ROOT = Path(__file__).resolve().parents[1]
BANDS_HZ = ((0.0, 2.0), (2.0, 5.0), (5.0, 10.0), (10.0, 20.0), (20.0, 50.0), (50.0, 500.0))
HELD_S = (2.0, 4.0)
"""step_moving holds its final pressure from here to the motion's start."""


def plant_copy(sc: Scenario, changes: dict[str, Any]) -> Scenario:
    """``sc`` on its plant with ``changes`` (PlantParams fields, validated)."""
    return dataclasses.replace(sc, plant=with_overrides(sc.plant, changes, 'noise-floor plant'))


def no_inverse(cfg: config_file.ControllerConfig, kind: str) -> config_file.ControllerConfig:
    """``cfg`` sending the voltage it solves for unchanged (for a plant without play)."""
    return tuning.apply(cfg, kind, {'valve_hysteresis_v': 0.0})


def cell(kind: str, cfg: config_file.ControllerConfig, sc: Scenario) -> tuple[str, float]:
    """('max / mean, TV' of one run, its true mean [Pa])."""
    figures = true_figures(runner.run(sc, kind, config=cfg).data, sc)
    return figures.cell(), figures.mean_pa


def held_spectrum(kind: str, cfg: config_file.ControllerConfig, sc: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """(frequency [Hz], one-sided power density [Pa^2/Hz]) of the true error while the step is held."""
    data = runner.run(sc, kind, config=cfg).data
    t = data['time_s']
    e = (data['p_b_true_pa'] - data['p_b_desired_pa'])[(t >= HELD_S[0]) & (t < HELD_S[1])]
    e = e - e.mean()
    period = sc.period_s
    density = 2.0 * period * np.abs(np.fft.rfft(e)) ** 2 / len(e)
    return np.fft.rfftfreq(len(e), period), density


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--plot', help='PNG of the held step\'s true-error spectrum, both controllers')
    args = ap.parse_args()
    references = [scenario_file.load(ROOT / f'config/scenarios/{n}.yaml') for n in ('step_moving', 'sine_moving')]
    files = {kind: config_file.load(ROOT / f'config/{kind}.yaml') for kind in ('arc', 'pid')}
    quiet: dict[str, Any] = {'pressure_noise_std_pa': 0.0, 'position_noise_std_m': 0.0}
    plants: list[tuple[str, dict[str, Any], bool]] = [('as shipped, on the scenario', {}, False),
              ('the same gains, chamber B\'s filter the other way', {}, False),
              ('plant without play (no inverse)', {'valve_hysteresis_enabled': False}, True),
              ('position noise off, plant without play', {'valve_hysteresis_enabled': False,
                                                          'position_noise_std_m': 0.0}, True),
              ('sensor noise off', quiet, False),
              ('sensor noise off, plant without play', {**quiet, 'valve_hysteresis_enabled': False}, True)]
    print('In process, seed 1: true max / mean [kPa], TV(u) [V/s].')
    print('| | step_moving | sine_moving |\n|---|---|---|')
    means: dict[tuple[str, str, str], float] = {}
    for kind, cfg in files.items():
        for label, changes, play_off in plants:
            run_cfg = no_inverse(cfg, kind) if play_off else cfg
            if 'other way' in label:  # driven by the model where the file's is not, and the other way round
                run_cfg = dataclasses.replace(cfg, kalman=dataclasses.replace(
                    cfg.kalman, model_input=not cfg.kalman.model_input))
                label = f"{label} ({'driven by the model' if run_cfg.kalman.model_input else 'Eq. 23-25'})"
            cells = []
            for sc in references:
                text, mean = cell(kind, run_cfg, plant_copy(sc, changes))
                cells.append(text)
                means[(kind, label, sc.name)] = mean
            print(f'| {kind.upper()}, {label} | ' + ' | '.join(cells) + ' |')
    for sc in references:
        ratios = [means[('pid', label, sc.name)] / means[('arc', label, sc.name)] for label, _, _ in plants
                  if 'other way' not in label]
        print(f'{sc.name}: PID / ARC true mean, row by row: ' + ', '.join(f'{r:.2f}x' for r in ratios))

    arc = files['arc'].arc
    k, gamma = arc.small_signal_loop()
    band = arc.noise_bandwidth_hz()
    print(f'\nARC linearised at rest: k = k_p + k_s1/eta = {k:.2f} 1/s, Gamma_1 = {arc.gamma_d_per_s:.0f} 1/s^2 '
          f'times the small-error ratio {arc.gamma_d_small_error_ratio:.3g} = {gamma:.0f} 1/s^2: a mode at '
          f'{math.sqrt(gamma) / (2 * math.pi):.1f} Hz damped {k / (2 * math.sqrt(gamma)):.2f}; noise bandwidth '
          f'B = {band:.1f} Hz (feedback {k / 4:.1f}, adaptation {gamma / (4 * k):.1f})')
    if files['arc'].kalman.model_input:
        print("  (the seed's filter's closed form: ARC's file drives chamber B's filter by the model, which "
              "passes less of the noise than the loop's bandwidth says; docs/equations.md)")
    for sc in references:
        sigma = sc.plant.pressure_noise_std_pa
        predicted = math.sqrt(2.0 / math.pi) * sigma * math.sqrt(2.0 * sc.period_s * band)
        measured = means[('arc', 'position noise off, plant without play', sc.name)]
        print(f'  {sc.name}: sensor noise {sigma:.0f} Pa -> predicted true mean {predicted / 1e3:.3f} kPa; run '
              f'{measured / 1e3:.3f} kPa (pressure noise alone, no play), '
              f'{means[("arc", "sensor noise off, plant without play", sc.name)] / 1e3:.3f} kPa without noise')

    step = references[0]
    noisy = plant_copy(step, {'valve_hysteresis_enabled': False, 'position_noise_std_m': 0.0})
    silent = plant_copy(step, {**quiet, 'valve_hysteresis_enabled': False})
    print(f'\nstep_moving held ({HELD_S[0]:.0f}-{HELD_S[1]:.0f} s), plant without play: share of the true '
          "error's power by band [Hz]")
    columns = ' | '.join(f'{lo:g}-{hi:g}' for lo, hi in BANDS_HZ)
    print(f'| | {columns} | rms [Pa] |\n' + '|---' * (len(BANDS_HZ) + 2) + '|')
    spectra = {}
    for kind, cfg in files.items():
        for label, sc in (('sensor noise', noisy), ('no noise', silent)):
            f, density = held_spectrum(kind, no_inverse(cfg, kind), sc)
            spectra[(kind, label)] = (f, density)
            total = density.sum()
            shares = [density[(f >= lo) & (f < hi)].sum() / total for lo, hi in BANDS_HZ]
            rms = math.sqrt(total * (f[1] - f[0]))
            print(f'| {kind.upper()}, {label} | ' + ' | '.join(f'{s:.2f}' for s in shares) + f' | {rms:.0f} |')
    if args.plot:
        import matplotlib
        matplotlib.use('Agg')
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(8, 4.5))
        for (kind, label), (f, density) in spectra.items():
            width = 8  # bins of 0.5 Hz averaged over 4 Hz, so the lines can be told apart
            smooth = np.convolve(density, np.ones(width) / width, mode='same')
            ax.loglog(f[1:], smooth[1:], lw=1.0, ls='-' if label == 'sensor noise' else ':',
                      color='C0' if kind == 'arc' else 'C1', label=f'{kind.upper()}, {label}')
        f = spectra[('arc', 'sensor noise')][0][1:]
        s = 2j * np.pi * f
        closed = np.abs((k * s + gamma) / (s**2 + k * s + gamma)) ** 2
        sigma = step.plant.pressure_noise_std_pa
        ax.loglog(f, 2.0 * sigma**2 * step.period_s * closed, lw=1.0, ls='--', color='0.4',
                  label='ARC linearised: 2 sigma$^2$ T$_s$ |T(j2$\\pi$f)|$^2$')
        ax.set_xlabel('frequency [Hz]')
        ax.set_ylabel('true error density [Pa$^2$/Hz]')
        ax.set_title('step_moving held 2-4 s, plant without play: the sensor noise the loop passes')
        ax.grid(alpha=0.3, which='both')
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(args.plot, dpi=110)
        print(f'plotted to {args.plot}')


if __name__ == '__main__':
    main()

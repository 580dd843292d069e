"""`make spool-play`: what inverting the valve spool's play buys, measured (docs/explanation/fast_transients.md).

Every row runs in process on the reference scenarios with their own seed and prints the true
max / mean error [kPa] and TV(u) [V/s], and the family cost the tuner minimises (its 15 runs on
the tuner's seeds, unweighted, :func:`pneumatic_arc.experiment.tuning.evaluate`). It starts
from gains tuned without the inverse (``config/experiments/family_cost/``, on the unweighted
family cost). Rows: those files as they are; their gains with the play
inverted at every reversal and with reversals under half the play let through; their gains on a
plant without play; the gains the tuning
procedure found with the inverse on, on the family and on the reference scenarios alone
(``config/experiments/spool_play/``, each file's header names its command). Then the holds with
the sensor noise off, and ``--plot FILE``: the held step's true error with and without the
inverse.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import numpy as np

from pneumatic_arc.control.area_map import measured_play_v
from pneumatic_arc.evaluation.metrics import true_figures
from pneumatic_arc.experiment import config as config_file
from pneumatic_arc.experiment import runner, tuning
from pneumatic_arc.experiment import scenario as scenario_file
from pneumatic_arc.experiment.scenario import Scenario

ROOT = Path(__file__).resolve().parents[1]
EXPERIMENTS = ROOT / 'config/experiments/spool_play'
BEFORE = ROOT / 'config/experiments/family_cost'
"""Gains tuned on the unweighted family cost, without the inverse: this bench's start."""


def with_play(cfg: config_file.ControllerConfig, kind: str, width_v: float,
              reversal_v: float) -> config_file.ControllerConfig:
    """``cfg`` with the controller's play inverse set."""
    return tuning.apply(cfg, kind, {'valve_hysteresis_v': width_v, 'valve_play_reversal_v': reversal_v})


def reference_cells(kind: str, cfg: config_file.ControllerConfig, references: list[Scenario]) -> list[str]:
    """True max / mean [kPa] and TV(u) [V/s] on each reference scenario, its own seed."""
    return [true_figures(runner.run(sc, kind, config=cfg).data, sc).cell() for sc in references]


def held_error_pa(kind: str, cfg: config_file.ControllerConfig, sc: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """(time [s], true error [Pa]) while the step is held, 2-4 s."""
    data = runner.run(sc, kind, config=cfg).data
    held = (data['time_s'] >= 2.0) & (data['time_s'] < 4.0)
    return data['time_s'][held], (data['p_b_true_pa'] - data['p_b_desired_pa'])[held]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--plot', help='PNG of the held step with and without the inverse, noise off')
    args = ap.parse_args()
    measured = measured_play_v(config_file.DEFAULT_AREA_MAP)
    if measured is None:
        raise SystemExit(f'{config_file.DEFAULT_AREA_MAP} has no spool_play_v: run pneumatic-arc identify-valve.')
    play = measured
    references = [scenario_file.load(ROOT / f'config/scenarios/{n}.yaml') for n in ('step_moving', 'sine_moving')]
    family, ones = tuning.shipped_family(ROOT / 'config' / 'scenarios', weighted=False)
    no_play = [dataclasses.replace(sc, plant=dataclasses.replace(sc.plant, valve_hysteresis_enabled=False))
               for sc in references]
    print(f"The spool's play measured by identify-valve: {play:.4f} V. In process, seed 1: true max / mean [kPa], "
          'TV(u) [V/s]; family cost on the tuner\'s 15 runs.')
    print('| | step_moving | sine_moving | family cost |\n|---|---|---|---|')
    files = {kind: config_file.load(BEFORE / f'{kind}.yaml') for kind in ('arc', 'pid')}
    for kind, before in files.items():
        rows = [('family-cost gains, no inverse', before, references),
                ('family-cost gains, inverse at every reversal', with_play(before, kind, play, 0.0), references),
                ('family-cost gains, inverse, reversal 0.02 V', with_play(before, kind, play, 0.02), references),
                ('family-cost gains, no inverse, plant without play', before, no_play),
                ('re-tuned with the inverse (family)', config_file.load(EXPERIMENTS / f'{kind}_family.yaml'),
                 references),
                ('inverse, tuned on the two reference scenarios only',
                 config_file.load(EXPERIMENTS / f'{kind}_reference_only.yaml'), references)]
        for label, cfg, scs in rows:
            cost = '-' if scs is no_play else f'{tuning.evaluate((kind, family, cfg, {}, ones)):.4f}'
            print(f'| {kind.upper()}, {label} | ' + ' | '.join(reference_cells(kind, cfg, scs)) + f' | {cost} |')
    quiet = dataclasses.replace(references[0], plant=dataclasses.replace(references[0].plant,
                                                                         pressure_noise_std_pa=0.0))
    quiet_no_play = dataclasses.replace(quiet, plant=dataclasses.replace(quiet.plant, valve_hysteresis_enabled=False))
    print('\nstep_moving held (2-4 s), sensor noise off: mean |true error| [kPa]')
    traces = {}
    for kind, before in files.items():
        cases = {'no inverse': (before, quiet),
                 'inverse at every reversal': (with_play(before, kind, play, 0.0), quiet),
                 'plant without play': (before, quiet_no_play)}
        means = []
        for label, (cfg, sc) in cases.items():
            t, e = held_error_pa(kind, cfg, sc)
            traces[(kind, label)] = (t, e)
            means.append(f'{label} {np.mean(np.abs(e)) / 1e3:.3f}')
        print(f'  {kind.upper()}: ' + ', '.join(means))
    if args.plot:
        import matplotlib
        matplotlib.use('Agg')
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True)
        for ax, kind in zip(axes, ('arc', 'pid'), strict=True):
            for label in ('no inverse', 'inverse at every reversal'):
                t, e = traces[(kind, label)]
                ax.plot(t, e / 1e3, lw=0.9, label=label)
            ax.set_ylabel(f'{kind.upper()} true e [kPa]')
            ax.grid(alpha=0.3)
            ax.legend(loc='upper right', fontsize=8)
        axes[0].set_title(f"step_moving held, sensor noise off: the spool's {play:.3f} V play hunted, and inverted")
        axes[1].set_xlabel('time [s]')
        fig.tight_layout()
        fig.savefig(args.plot, dpi=110)
        print(f'plotted to {args.plot}')


if __name__ == '__main__':
    main()

"""`make play-decision`: what the play inverse's decision and reversal settings buy.

Written up in docs/explanation/noise_and_peaks.md.

The inverse of the spool's play changes side once the voltage it decides on (the voltage wanted,
low-passed with ``valve_play_decision_time_constant_s``) has reversed by r + kappa s
(``valve_play_reversal_v``, ``valve_play_reversal_noise_ratio`` times the measured noise s). This
bench sets those three by hand over ARC's file (``--config``, the shipped one by default),
nothing else changed, and prints for each setting: the true max / mean [kPa] and TV(u) [V/s]
on the reference scenarios (seed 1), the medians over seeds 1-20 of the true-mean margin PID /
ARC (PID's shipped file throughout), and the weighted family cost the tuner minimises
(:func:`pneumatic_arc.experiment.tuning.evaluate`, its 15 runs on the tuner's seeds, the shipped
weights). Then the family cost alone on a grid of decision time constant and reversal (kappa at
its box's floor), and run by run on the tuner's seeds, the file's own setting against
:data:`COMPARED`: where the cost moves.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import seed_spread

from pneumatic_arc.evaluation.metrics import true_figures
from pneumatic_arc.experiment import config as config_file
from pneumatic_arc.experiment import engine, runner, tuning
from pneumatic_arc.experiment import scenario as scenario_file

ROOT = Path(__file__).resolve().parents[1]
TAU = 'valve_play_decision_time_constant_s'
REVERSAL = 'valve_play_reversal_v'
KAPPA = 'valve_play_reversal_noise_ratio'
ROWS: tuple[tuple[float, float, float], ...] = ((0.0, 0.0212723, 0.0), (0.0, 0.010, 0.0), (0.0, 0.005, 0.0),
                                                (0.00144, 0.010, 0.0), (0.00144, 0.005, 0.0), (0.0, 0.005, 2.0),
                                                (0.0, 0.003, 3.0))
"""(decision time constant [s], reversal [V], noise ratio), after the file's own: a fixed 21 mV
reversal (half the play) first; 1.44 ms is a = 0.5 at 1 kHz."""
COMPARED = (0.00144, 0.010, 0.0)
"""The setting the family's runs are compared on, one by one, against the file's own."""
GRID_TAU_S = (0.0005, 0.001, 0.002, 0.004)
GRID_REVERSAL_V = (0.015, 0.0212723, 0.03)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--seeds', type=int, default=20, help='seeds 1..N for the margins\' medians (default 20)')
    ap.add_argument('--jobs', type=int, default=2, help='worker processes')
    ap.add_argument('--config', default=str(ROOT / 'config' / 'arc.yaml'), help="ARC's file (default: the shipped)")
    args = ap.parse_args()
    if args.seeds < 1:
        raise SystemExit(f'--seeds must be at least 1, not {args.seeds}.')
    seeds = list(range(1, args.seeds + 1))
    shipped = config_file.load(Path(args.config))
    references = [scenario_file.load(ROOT / 'config' / 'scenarios' / f'{n}.yaml') for n in seed_spread.REFERENCES]
    family, weights = tuning.shipped_family(ROOT / 'config' / 'scenarios')
    base = tuning.config_in_box('arc', shipped)

    def values(tau_s: float, reversal_v: float, kappa: float = 0.0) -> dict[str, float]:
        """The searched values of the file with the three set (0: the box's floor)."""
        box = tuning.SEARCH_SPACE['arc']
        return {**base, TAU: max(tau_s, box[TAU][0]), REVERSAL: reversal_v, KAPPA: max(kappa, box[KAPPA][0])}

    print(f'ARC, {args.config} with the play inverse set by hand. Seed 1: true max / mean [kPa], TV(u) [V/s]; '
          f'the true-mean margin PID / ARC, median over seeds 1-{seeds[-1]}; the weighted family cost.')
    print('| decision tau [ms] | reversal r [mV] | noise ratio kappa | step_moving | sine_moving | '
          'median mean margin step / sine | family cost |\n|---|---|---|---|---|---|---|')
    own = (shipped.arc.valve_play_decision_time_constant_s, shipped.arc.valve_play_reversal_v,
           shipped.arc.valve_play_reversal_noise_ratio)
    rows = [own, *ROWS]
    with engine.executor(args.jobs, None) as run:
        costs = list(run(tuning.evaluate, [('arc', family, shipped, values(*row), weights) for row in rows]))
        pid = seed_spread.seeded(run, seeds, {})
        for (tau_s, reversal_v, kappa), cost in zip(rows, costs, strict=True):
            changes = {TAU: tau_s, REVERSAL: reversal_v, KAPPA: kappa}
            cfg = tuning.apply(shipped, 'arc', changes)
            cells = [true_figures(runner.run(sc, 'arc', config=cfg).data, sc).cell() for sc in references]
            arc = seed_spread.seeded(run, seeds, {'arc': changes})
            medians = [np.median(pid[(n, 'pid')][:, 0] / arc[(n, 'arc')][:, 0]) for n in seed_spread.REFERENCES]
            print(f'| {tau_s * 1e3:.3g} | {reversal_v * 1e3:.1f} | {kappa:.3g} | ' + ' | '.join(cells)
                  + f' | {medians[0]:.2f}x / {medians[1]:.2f}x | {cost:.4f} |')
        grid = [(t, r) for t in GRID_TAU_S for r in GRID_REVERSAL_V]
        grid_costs = list(run(tuning.evaluate, [('arc', family, shipped, values(t, r), weights) for t, r in grid]))
    print('\nWeighted family cost, decision tau [ms] (rows) by reversal [mV] (columns):')
    print('| tau \\ r | ' + ' | '.join(f'{r * 1e3:.1f}' for r in GRID_REVERSAL_V) + ' |\n'
          + '|---' * (len(GRID_REVERSAL_V) + 1) + '|')
    for i, tau_s in enumerate(GRID_TAU_S):
        row = grid_costs[i * len(GRID_REVERSAL_V):(i + 1) * len(GRID_REVERSAL_V)]
        print(f'| {tau_s * 1e3:g} | ' + ' | '.join(f'{c:.4f}' for c in row) + ' |')
    print(f'\nThe family run by run on the tuner\'s seeds: true max / mean [kPa], TV [V/s] and J, the file against '
          f'tau {COMPARED[0] * 1e3:g} ms, reversal {COMPARED[1] * 1e3:g} mV, kappa {COMPARED[2]:g}; plant variants as '
          'tuning.SHIPPED_VARIANTS (1: the slow corner, 1 kPa sensor noise; 2: the fast one, 0.25 kPa).')
    print('| run | weight | the file | J | compared | J |\n|---|---|---|---|---|---|')
    compared = tuning.apply(shipped, 'arc', {TAU: COMPARED[0], REVERSAL: COMPARED[1], KAPPA: COMPARED[2]})
    plants = ('nominal', *(f'variant {i + 1}' for i in range(len(tuning.SHIPPED_VARIANTS))))
    for i, (sc, weight) in enumerate(zip(family, weights, strict=True)):  # with_variants' order
        cells = []
        for cfg in (shipped, compared):
            result = runner.run(sc, 'arc', seed=sc.seed + tuning.TUNING_SEED_OFFSET, config=cfg)
            cells.append(f'{true_figures(result.data, sc).cell()} | {tuning.cost_of(result):.4f}')
        name = f"{sc.name.split(' [')[0]}, {plants[i // len(tuning.SHIPPED_FAMILY)]}"
        print(f'| {name} | {weight:g} | ' + ' | '.join(cells) + ' |')


if __name__ == '__main__':
    main()

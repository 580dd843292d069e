"""`make seed-spread`: how much the quoted margins owe to the reference scenarios' noise seed.

Written up in docs/explanation/results.md.

The reference scenarios run on seed 1, and every result is quoted on it. The same scenarios, the
same shipped files, in process, on seeds 1 to N (``--seeds``, 20 by default) show what another
draw of the sensor noise does: for each scenario and controller the true mean, the true peak and
TV(u), and the ratios PID / ARC of the true mean and the true peak seed by seed (the margins
whose aims are 1.5x and 2x), with their median, range and the share of seeds that meets
each aim. ``--plot FILE`` draws both ratios seed by seed, seed 1 marked.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from pneumatic_arc.evaluation.metrics import true_figures
from pneumatic_arc.experiment import config as config_file
from pneumatic_arc.experiment import engine, runner, tuning
from pneumatic_arc.experiment import scenario as scenario_file

ROOT = Path(__file__).resolve().parents[1]
REFERENCES = ('step_moving', 'sine_moving')
AIMS = {'mean': 1.5, 'peak': 2.0}
"""The aims for the margins PID / ARC on the reference scenarios."""

Work = tuple[str, str, int, dict[str, float]]
"""(scenario name, controller, seed, controller parameters set over the shipped file's)."""


def one_run(work: Work) -> tuple[float, float, float]:
    """(true mean [Pa], true peak [Pa], TV(u) [V/s]) of one seeded run with the shipped file."""
    name, kind, seed, changes = work
    sc = scenario_file.load(ROOT / 'config' / 'scenarios' / f'{name}.yaml')
    cfg = tuning.apply(config_file.load(ROOT / 'config' / f'{kind}.yaml'), kind, changes)
    figures = true_figures(runner.run(sc, kind, seed=seed, config=cfg).data, sc)
    return figures.mean_pa, figures.peak_pa, figures.tv_v_per_s


def seeded(run: engine.Map[Work, tuple[float, float, float]], seeds: list[int],
           changes: dict[str, dict[str, float]]) -> dict[tuple[str, str], np.ndarray]:
    """(scenario, controller) -> rows (true mean, true peak, TV) seed by seed; ``changes`` by controller."""
    keys = [(name, kind) for name in REFERENCES for kind in ('arc', 'pid')]
    results = list(run(one_run, [(name, kind, seed, changes.get(kind, {})) for name, kind in keys for seed in seeds]))
    n = len(seeds)
    return {key: np.array(results[i * n:(i + 1) * n]) for i, key in enumerate(keys)}


def spread(values: np.ndarray) -> str:
    """'median (min-max)' of a column."""
    return f'{np.median(values):.3f} ({values.min():.3f}-{values.max():.3f})'


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--seeds', type=int, default=20, help='seeds 1..N (default 20)')
    ap.add_argument('--jobs', type=int, default=2, help='worker processes')
    ap.add_argument('--plot', help='PNG of the margins seed by seed')
    args = ap.parse_args()
    if args.seeds < 1:
        raise SystemExit(f'--seeds must be at least 1, not {args.seeds}.')
    seeds = list(range(1, args.seeds + 1))
    with engine.executor(args.jobs, None) as run:
        table = seeded(run, seeds, {})
    print(f'In process, the shipped files, seeds 1-{seeds[-1]}: median (min-max) over the seeds; true errors [kPa], '
          'TV(u) [V/s].')
    print('| scenario | controller | true mean | true peak | TV |\n|---|---|---|---|---|')
    for (name, kind), r in table.items():
        print(f'| {name} | {kind.upper()} | {spread(r[:, 0] / 1e3)} | {spread(r[:, 1] / 1e3)} | '
              f'{np.median(r[:, 2]):.1f} ({r[:, 2].min():.1f}-{r[:, 2].max():.1f}) |')
    print('\nMargins PID / ARC, seed by seed: seed 1 (the quoted one), median, min-max, seeds meeting the aim.')
    print('| scenario | margin | seed 1 | median | min-max | meets the aim |\n|---|---|---|---|---|---|')
    ratios = {}
    for name in REFERENCES:
        arc, pid = table[(name, 'arc')], table[(name, 'pid')]
        for column, what in enumerate(('mean', 'peak')):
            ratio = pid[:, column] / arc[:, column]
            ratios[(name, what)] = ratio
            met = int(np.sum(ratio >= AIMS[what]))
            print(f'| {name} | true {what} (aim {AIMS[what]:g}x) | {ratio[0]:.2f}x | {np.median(ratio):.2f}x | '
                  f'{ratio.min():.2f}-{ratio.max():.2f}x | {met} of {len(seeds)} |')
    if args.plot:
        import matplotlib
        matplotlib.use('Agg')
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(1, 2, figsize=(9, 4), sharex=True)
        for ax, what in zip(axes, ('mean', 'peak'), strict=True):
            for j, name in enumerate(REFERENCES):
                ratio = ratios[(name, what)]
                ax.plot(seeds, ratio, 'o', ms=4, color=f'C{j}', label=name)
                ax.plot(seeds[:1], ratio[:1], 's', ms=8, mfc='none', color=f'C{j}')
            ax.axhline(AIMS[what], color='k', lw=0.8, ls='--', label=f'aim {AIMS[what]:g}x')
            ax.set_title(f'true {what} error, PID / ARC')
            ax.set_xlabel('noise seed (square: seed 1, the quoted one)')
            ax.grid(alpha=0.3)
        axes[0].set_ylabel('margin [x]')
        axes[0].legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(args.plot, dpi=110)
        print(f'wrote {args.plot}')


if __name__ == '__main__':
    main()

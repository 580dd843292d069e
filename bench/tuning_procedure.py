"""`make tuning-procedure`: the procedure that chose the shipped gains, run for both controllers.

docs/explanation/gains.md says what it found. For each controller alike, on the shipped files' family
(:data:`pneumatic_arc.experiment.tuning.SHIPPED_FAMILY`, its plant variants and weights, the cost
of :func:`pneumatic_arc.experiment.tuning.evaluate`), budget 200, two workers, the controller's
file inverting the spool's play measured by ``identify-valve`` (``valve_hysteresis_v``):

1. Optuna CMA-ES from the box centre (trial 0 the code defaults);
2. the legacy search (a third of the budget uniform in the box, then a shrinking Gaussian about
   the best), from the code defaults;
3. Optuna CMA-ES started at the best gains known before it (trial 0 and the CMA-ES mean): once
   with the inverse (the best of 1, 2 and the previous gains with it), once without (the
   previous gains without it), and once with chamber B's Kalman filter driven by the model
   (``model_input``, docs/equations.md) from the lowest cost of those;
4. the compass search (:mod:`pneumatic_arc.experiment.compass_search`) three times, from the
   lowest cost of each kind of file: with the inverse, without it (each of its search (3) and
   the previous gains), and driven by the model (its search (3)): one parameter at a time, where
   CMA-ES's joint steps miss what one parameter alone finds (after a grid of the play threshold's
   pair, reversal and noise ratio, where the file inverts the play).

The previous gains are the gains tuned on the same weighted cost for the seed's Kalman filter
(``config/experiments/seed_filter/``, no model-driven filter). It prints each search's best cost
and the trial that first reached it, and the previous gains' costs; the lowest cost is what the
procedure ships (the commands in the shipped files' headers are the winning search, run by
``pneumatic-arc tune``: the same functions, the same answer; ``--write-start DIR`` writes the
files the compass searches start from, for that command). About 30 minutes on two cores.
``--budget`` shortens it (a smoke run, not the shipped answer).
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

from pneumatic_arc.control.area_map import measured_play_v
from pneumatic_arc.experiment import compass_search, optuna_search, tuning
from pneumatic_arc.experiment import config as config_file
from pneumatic_arc.experiment.scenario import Scenario

ROOT = Path(__file__).resolve().parents[1]
BEFORE = ROOT / 'config/experiments/seed_filter'
"""The gains tuned for the seed's Kalman filter (no model-driven filter): the previous gains."""


def best(trials: list[tuning.Trial]) -> tuple[tuning.Trial, int]:
    """The lowest-cost trial and the index at which that cost was first reached."""
    top = min(trials, key=lambda t: t.cost)
    return top, next(i for i, t in enumerate(trials) if t.cost == top.cost)


@dataclasses.dataclass(frozen=True)
class Family:
    """What every search of the procedure runs on."""

    scenarios: list[Scenario]
    weights: list[float]
    budget: int
    jobs: int


def search(kind: str, family: Family, label: str, cfg: config_file.ControllerConfig, sampler: str,
           start: dict[str, float] | None = None) -> tuple[str, tuning.Trial]:
    """One search of the procedure: its table row and its best trial (the row also printed)."""
    began = time.monotonic()
    if sampler == 'legacy':
        trials = tuning.tune(kind, family.scenarios, cfg, budget=family.budget, jobs=family.jobs,
                             weights=family.weights)
    elif sampler == 'compass':
        trials = compass_search.tune(kind, family.scenarios, cfg, budget=family.budget, jobs=family.jobs,
                                     weights=family.weights)
    else:
        trials = optuna_search.tune(kind, family.scenarios, cfg, budget=family.budget, sampler=sampler,
                                    jobs=family.jobs, weights=family.weights, start=start)
    top, index = best(trials)
    row = f'| {kind.upper()} | {label} | {top.cost:.4f} ({index}) |'
    print(row, f'{time.monotonic() - began:.0f} s;', ', '.join(f'{k} = {v:.6g}' for k, v in top.values.items()),
          flush=True)
    return row, top


def model_driven(cfg: config_file.ControllerConfig) -> config_file.ControllerConfig:
    """``cfg`` with chamber B's Kalman filter driven by the model (``model_input``)."""
    return dataclasses.replace(cfg, kalman=dataclasses.replace(cfg.kalman, model_input=True))


def procedure(kind: str, family: Family, play_v: float, write_start: Path | None) -> list[str]:
    """Searches (1), (2), the previous gains' costs, the searches (3) and (4) for one controller: rows."""
    shipped = config_file.load(BEFORE / f'{kind}.yaml')
    before = tuning.apply(shipped, kind, {'valve_hysteresis_v': 0.0})
    with_inverse = tuning.apply(shipped, kind, {'valve_hysteresis_v': play_v})
    row1, first = search(kind, family, '(1) CMA-ES, box centre, code defaults first', with_inverse, 'cmaes')
    row2, second = search(kind, family, '(2) legacy, from the code defaults', with_inverse, 'legacy')
    rows = [row1, row2]
    # each as a search started at it has it: its values in the box (the reversal at least 1 mV)
    previous = {name: tuning.evaluate((kind, family.scenarios, cfg, tuning.config_in_box(kind, cfg), family.weights))
                for name, cfg in (('no inverse', before), ('with the inverse', with_inverse))}
    for name, cost in previous.items():
        rows.append(f'| {kind.upper()} | previous gains, {name} | {cost:.4f} (-) |')
        print(rows[-1], flush=True)
    # (3) with the inverse: from the best of (1), (2) and the previous gains with it
    starts = {'(1)': (first.values, first.cost), '(2)': (second.values, second.cost),
              'the previous gains': (tuning.config_in_box(kind, with_inverse), previous['with the inverse'])}
    label, (values, _) = min(starts.items(), key=lambda item: item[1][1])
    start = tuning.apply(with_inverse, kind, values)
    row3, third = search(kind, family, f'(3) CMA-ES from {label}, with the inverse', start, 'cmaes',
                         tuning.config_in_box(kind, start))
    row3b, third_b = search(kind, family, '(3) CMA-ES from the previous gains, no inverse', before, 'cmaes',
                            tuning.config_in_box(kind, before))
    rows += [row3, row3b]
    # the best of each kind of file: with the play's inverse, without it
    branches = {'with the inverse': min([('(3) with the inverse', tuning.apply(start, kind, third.values), third.cost),
                                         ('the previous gains with the inverse', with_inverse,
                                          previous['with the inverse'])], key=lambda b: b[2]),
                'without it': min([('(3) without it', tuning.apply(before, kind, third_b.values), third_b.cost),
                                   ('the previous gains without it', before, previous['no inverse'])],
                                  key=lambda b: b[2])}
    # (3) once more with the filter driven by the model, from the lowest cost so far
    label, cfg, _ = min(branches.values(), key=lambda b: b[2])
    driven = model_driven(cfg)
    row3c, third_c = search(kind, family, f'(3) CMA-ES from {label}, the filter driven by the model', driven,
                            'cmaes', tuning.config_in_box(kind, driven))
    rows.append(row3c)
    branches['driven by the model'] = ('(3) driven by the model', tuning.apply(driven, kind, third_c.values),
                                       third_c.cost)
    # (4) the compass search from the lowest cost of each kind (a file's gains: the best trial put into it)
    for slug, (label, cfg, _) in branches.items():
        if write_start is not None:  # the file `pneumatic-arc tune --sampler compass --from-config` reads
            write_start.mkdir(parents=True, exist_ok=True)
            config_file.write(write_start / f"{kind}-{slug.replace(' ', '-')}.yaml", cfg, kind,
                              f'the start of the compass search (4) {slug}: {label}')
        rows.append(search(kind, family, f'(4) compass, {slug}, from {label}', cfg, 'compass')[0])
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--budget', type=int, default=200, help='candidates a search (200: the shipped procedure)')
    ap.add_argument('--jobs', type=int, default=2, help='worker processes')
    ap.add_argument('--write-start', type=Path, default=None, metavar='DIR',
                    help="write each controller's start of the compass search (4) to DIR/<controller>.yaml")
    args = ap.parse_args()
    play = measured_play_v(config_file.DEFAULT_AREA_MAP)
    if play is None:
        raise SystemExit(f'{config_file.DEFAULT_AREA_MAP} has no spool_play_v: run pneumatic-arc identify-valve.')
    scenarios, weights = tuning.shipped_family(ROOT / 'config' / 'scenarios')
    family = Family(scenarios, weights, args.budget, args.jobs)
    print(f'{len(scenarios)} runs a candidate, weights {sorted(set(weights))}; inverse of a {play:.4f} V play; '
          f'budget {args.budget}', flush=True)
    rows = procedure('arc', family, play, args.write_start) + procedure('pid', family, play, args.write_start)
    print('\n| controller | search | cost (trial first reaching it) |\n|---|---|---|')
    print('\n'.join(rows))


if __name__ == '__main__':
    main()

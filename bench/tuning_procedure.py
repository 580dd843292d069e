"""`make tuning-procedure`: the procedure that chose the shipped gains, run for both controllers.

README, "How the gains were chosen". For each controller alike, on the shipped files' family
(:data:`pneumatic_arc.experiment.tuning.SHIPPED_FAMILY`, its plant variants and weights, the cost
of :func:`pneumatic_arc.experiment.tuning.evaluate`), budget 200, two workers, the controller's
file inverting the spool's play measured by ``identify-valve`` (``valve_hysteresis_v``):

1. Optuna CMA-ES from the box centre (trial 0 the code defaults);
2. the legacy search (a third of the budget uniform in the box, then a shrinking Gaussian about
   the best), from the code defaults;
3. Optuna CMA-ES started at the best gains known before it (trial 0 and the CMA-ES mean): once
   with the inverse (the best of 1, 2 and the previous gains with it), once without (the
   previous gains without it);
4. the compass search (:mod:`pneumatic_arc.experiment.compass_search`) from the lowest cost of
   all the above, the previous gains included: one parameter at a time, where CMA-ES's joint
   steps miss what one parameter alone finds (after a grid of the play threshold's pair, reversal
   and noise ratio, where the file inverts the play).

The previous gains are the files shipped before this round (``config/experiments/error_schedule/``,
tuned on the same weighted cost before the play's inverse could decide its side on a low-passed
voltage or scale its reversal with the noise; the rounds before started from
``config/experiments/weighted_cost/`` and ``config/experiments/family_cost/``). It prints each
search's best cost and the trial that first reached it, and the previous gains' costs; the lowest
cost is what the procedure ships (the commands in the shipped files' headers are the winning
search, run by ``pneumatic-arc tune``: the same functions, the same answer). About 20 minutes here
(16 two rounds ago, with two searched parameters fewer). ``--budget`` shortens it (a smoke run, not the shipped answer).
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
BEFORE = ROOT / 'config/experiments/error_schedule'
"""The gains shipped before this round (no low-passed decision in the play's inverse): the previous gains."""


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


def procedure(kind: str, family: Family, play_v: float) -> list[str]:
    """Searches (1), (2), the previous gains' costs, both searches (3) and (4) for one controller: rows."""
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
    # (4) the compass search from the lowest cost of all (a file's gains: the best trial put into it)
    found = {'(3) with the inverse': (tuning.apply(start, kind, third.values), third.cost),
             '(3) without it': (tuning.apply(before, kind, third_b.values), third_b.cost),
             'the previous gains, no inverse': (before, previous['no inverse']),
             'the previous gains, with the inverse': (with_inverse, previous['with the inverse'])}
    label, (cfg, _) = min(found.items(), key=lambda item: item[1][1])
    rows.append(search(kind, family, f'(4) compass from {label}', cfg, 'compass')[0])
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--budget', type=int, default=200, help='candidates a search (200: the shipped procedure)')
    ap.add_argument('--jobs', type=int, default=2, help='worker processes')
    args = ap.parse_args()
    play = measured_play_v(config_file.DEFAULT_AREA_MAP)
    if play is None:
        raise SystemExit(f'{config_file.DEFAULT_AREA_MAP} has no spool_play_v: run pneumatic-arc identify-valve.')
    scenarios, weights = tuning.shipped_family(ROOT / 'config' / 'scenarios')
    family = Family(scenarios, weights, args.budget, args.jobs)
    print(f'{len(scenarios)} runs a candidate, weights {sorted(set(weights))}; inverse of a {play:.4f} V play; '
          f'budget {args.budget}', flush=True)
    rows = procedure('arc', family, play) + procedure('pid', family, play)
    print('\n| controller | search | cost (trial first reaching it) |\n|---|---|---|')
    print('\n'.join(rows))


if __name__ == '__main__':
    main()

"""`make aim-bounds`: how far ARC can go on the reference scenarios at all (docs/explanation/results.md).

The project aims, on the reference scenarios, for margins PID / ARC of at least 1.5x on the true
mean and 2x on the true peak, ARC's command staying smoother (TV). Against the shipped PID, at the
seed every result is quoted on, that asks ARC for a true mean of at most PID's / 1.5, a true peak
of at most PID's / 2 and a TV below PID's, on each scenario, all at once.

Every search below is the tuner's CMA-ES (:func:`optuna_search.tune`: the box of every parameter
ARC's tuning searches, batches of 8, seed 0), started (trial 0 and the CMA-ES mean) at the shipped
file, scored (:class:`tuning.Goal`) on the reference scenarios' own runs at their own seed, the
very noise draw the results are quoted on (which can only lower what it finds), and pricing
nothing but what it names (not the fast family, not the plant variants). What a search finds
bounds from above how far ARC as built can go; a search is not a proof that nothing lies beyond.

1. Each aim alone: for each scenario and figure, the lowest true mean or true peak, nothing else
   priced, then what that run's other figures and TV are.
2. All aims at once: over both scenarios, the largest of ARC's true mean / (PID's / 1.5), true peak
   / (PID's / 2) and TV / PID's TV; below 1 every aim is met. Once as shipped (chamber B's filter
   driven by the model) and once with the seed's filter (Eq. 23-25), the two kinds of file the
   tuning procedure ends with.
3. The step's peak on the same plant with perfect sensors (no noise, lag or quantisation) and
   without the spool's play (ARC's inverse off): how much of it the sensors cost.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import noise_floor

from pneumatic_arc.evaluation.metrics import TrueFigures, true_figures
from pneumatic_arc.experiment import config as config_file
from pneumatic_arc.experiment import optuna_search, runner, tuning
from pneumatic_arc.experiment import scenario as scenario_file
from pneumatic_arc.experiment.scenario import Scenario
from pneumatic_arc.experiment.tuning import Trial

ROOT = Path(__file__).resolve().parents[1]
REFERENCES = ('step_moving', 'sine_moving')
AIMS = {'true_mean': 1.5, 'true_peak': 2.0}
"""The aims for the margins PID / ARC on the reference scenarios."""
PERFECT_SENSORS = {'sensor_noise_enabled': False, 'sensor_quantisation_enabled': False, 'sensor_lag_enabled': False,
                   'velocity_noise_std_m_per_s': 0.0, 'valve_hysteresis_enabled': False}
"""The plant of the last search: sensors that report the truth, a spool without play."""


def figures(sc: Scenario, kind: str, cfg: config_file.ControllerConfig) -> TrueFigures:
    """True mean and peak [Pa] and TV(u) of ``sc`` at its own seed (the quoted run)."""
    return true_figures(runner.run(sc, kind, config=cfg).data, sc)


def limits(pid: TrueFigures) -> tuple[float, float, float]:
    """What the aims allow ARC on a run where the shipped PID has ``pid``: true mean, true peak [kPa], TV [V/s]."""
    return pid.mean_pa / 1000.0 / AIMS['true_mean'], pid.peak_pa / 1000.0 / AIMS['true_peak'], pid.tv_v_per_s


def lowest(scenarios: list[Scenario], cfg: config_file.ControllerConfig, goal: tuning.Goal, budget: int, jobs: int,
           label: str) -> tuple[Trial, int, config_file.ControllerConfig]:
    """(best trial, the trial at which its figure was first reached, the file with its values) of one search."""
    started = time.perf_counter()

    def progress(done: int, _trial: Trial, best: Trial) -> None:
        if done % 250 == 0 or done == budget:
            print(f'  {label}: {done}/{budget} trials, lowest {best.cost:.4f}, {time.perf_counter() - started:.0f} s',
                  file=sys.stderr, flush=True)

    trials = optuna_search.tune('arc', scenarios, cfg, budget=budget, sampler='cmaes', seed=0, jobs=jobs,
                                start=tuning.config_in_box('arc', cfg), goal=goal, progress=progress)
    best = min(trials, key=lambda tr: tr.cost)
    return best, trials.index(best), tuning.apply(cfg, 'arc', best.values)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--budget', type=int, default=2000, help='trials a search (default 2000)')
    ap.add_argument('--jobs', type=int, default=2, help='worker processes')
    args = ap.parse_args()
    if args.budget < 1 or args.jobs < 1:
        ap.error('--budget and --jobs must be at least 1.')
    shipped = {kind: config_file.load(ROOT / 'config' / f'{kind}.yaml') for kind in ('arc', 'pid')}
    references = [scenario_file.load(ROOT / 'config' / 'scenarios' / f'{name}.yaml') for name in REFERENCES]
    pid = [figures(sc, 'pid', shipped['pid']) for sc in references]
    arc = [figures(sc, 'arc', shipped['arc']) for sc in references]
    print(f'ARC, {args.budget}-trial CMA-ES searches on the reference scenarios at their own seed; '
          'true max / mean [kPa], TV(u) [V/s]')
    for sc, p, a in zip(references, pid, arc, strict=True):
        mean, peak, tv = limits(p)
        print(f'  {sc.name}: PID shipped {p.cell()}, ARC shipped {a.cell()}; the aims allow ARC a true mean '
              f'<= {mean:.3f}, a true peak <= {peak:.3f}, TV < {tv:.1f}')
    print('\n1. Each aim alone\n')
    print('| scenario | minimised alone | aim needs | lowest found (trial) | that run: max / mean, TV | aim met | '
          'TV below PID\'s |')
    print('|---|---|---|---|---|---|---|')
    for i, sc in enumerate(references):
        for j, figure in enumerate(AIMS):
            needed = limits(pid[i])[j]
            goal = tuning.Goal(figure, seed_offset=0)  # type: ignore[arg-type]
            best, first, found = lowest([sc], shipped['arc'], goal, args.budget, args.jobs, f'{sc.name} {figure}')
            run = figures(sc, 'arc', found)
            met = 'yes' if best.cost <= needed else f'no, {best.cost / needed - 1.0:+.0%}'
            smoother = 'yes' if run.tv_v_per_s < pid[i].tv_v_per_s else 'no'
            print(f'| {sc.name} | {figure.replace("_", " ")} | <= {needed:.3f} | {best.cost:.3f} ({first}) | '
                  f'{run.cell()} | {met} | {smoother} |', flush=True)
    print('\n2. All aims at once, both scenarios (the largest figure / allowed; below 1: all met)\n')
    print('| chamber B filter | largest ratio (trial) | step_moving: max / mean, TV | sine_moving: max / mean, TV | '
          'all met |')
    print('|---|---|---|---|---|')
    kinds = {'driven by the model (shipped)': shipped['arc'],
             "the seed's filter": dataclasses.replace(
                 shipped['arc'], kalman=dataclasses.replace(shipped['arc'].kalman, model_input=False))}
    goal = tuning.Goal('aims', seed_offset=0, limits=tuple(limits(p) for p in pid))
    for label, cfg in kinds.items():
        best, first, found = lowest(references, cfg, goal, args.budget, args.jobs, f'all aims, {label}')
        runs = [figures(sc, 'arc', found).cell() for sc in references]
        print(f'| {label} | {best.cost:.3f} ({first}) | {runs[0]} | {runs[1]} | '
              f'{"yes" if best.cost < 1.0 else "no"} |', flush=True)
    perfect = noise_floor.plant_copy(references[0], PERFECT_SENSORS)
    best, first, found = lowest([perfect], noise_floor.no_inverse(shipped['arc'], 'arc'),
                                tuning.Goal('true_peak', seed_offset=0), args.budget, args.jobs,
                                'step true_peak, perfect sensors')
    print(f'\n3. step_moving with perfect sensors and no play (inverse off), true peak alone: lowest '
          f'{best.cost:.3f} kPa (trial {first}), that run {figures(perfect, "arc", found).cell()}')


if __name__ == '__main__':
    main()

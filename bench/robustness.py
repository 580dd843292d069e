"""`make robustness`: ARC and PID (shipped gains) on plants far from the defaults, in process.

Each variant changes the reference scenarios' plant (the controllers are not told) and prints
the true-pressure max and mean error of both controllers. The last rows are a falling step that
ends with the carriage striking chamber A's end stop, and a CSV trajectory. A second table runs
the faster reference family (config/scenarios/family/) on the same plants.
"""

from __future__ import annotations

import tempfile
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from pneumatic_arc.evaluation.metrics import true_figures
from pneumatic_arc.experiment import runner, scenario, sweep

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / 'config' / 'scenarios'
def errors(sc: scenario.Scenario) -> str:
    cells = []
    for kind in ('arc', 'pid'):
        figures = true_figures(runner.run(sc, kind).data, sc)
        cells.append(f'{figures.peak_pa / 1e3:5.2f} / {figures.mean_pa / 1e3:4.2f}')
    return ' | '.join(cells)


def variant_row(name: str) -> str:
    cells = []
    for scn in ('step_moving', 'sine_moving'):
        sc = sweep.on_plant(scenario.load(SCENARIOS / f'{scn}.yaml'), sweep.FAR_FROM_DEFAULTS[name])
        cells.append(errors(sc))
    return f'| {name} | ' + ' | '.join(cells) + ' |'


FAMILY = ('fast_sine', 'fast_rising_step', 'fast_falling_step')


def family_row(name: str) -> str:
    cells = [errors(sweep.on_plant(scenario.load(SCENARIOS / 'family' / f'{f}.yaml'), sweep.FAR_FROM_DEFAULTS[name]))
             for f in FAMILY]
    return f'| {name} | ' + ' | '.join(cells) + ' |'


def special_rows() -> list[str]:
    tmp = Path(tempfile.mkdtemp(prefix='pneumatic_arc_robust_'))
    step = (SCENARIOS / 'step_moving.yaml').read_text()
    falling = sweep.falling_step(SCENARIOS / 'step_moving.yaml', tmp)
    (tmp / 'ref.csv').write_text('time_s,pressure_pa\n0,250000\n1,250000\n2,320000\n3,280000\n4.5,360000\n'
                                 '6,240000\n7.5,300000\n8,300000\n10,330000\n')
    csv = tmp / 'csv.yaml'
    csv.write_text(step.split('reference:')[0] + 'reference:\n  type: csv\n  path: ref.csv\n'
                   + 'motion:' + step.split('motion:')[1])
    return [f'| falling step 400 -> 200 kPa, end stop | {errors(falling)} | - | - |',
            f'| CSV trajectory (piecewise linear) | {errors(scenario.load(csv))} | - | - |']


def main() -> None:
    print('True chamber B error, max / mean [kPa], shipped gains, scenario seed 1:')
    print('| plant | step ARC | step PID | sine ARC | sine PID |')
    print('|---|---|---|---|---|')
    with ProcessPoolExecutor(2) as pool:
        for row in pool.map(variant_row, sweep.FAR_FROM_DEFAULTS):
            print(row, flush=True)
    for row in special_rows():
        print(row, flush=True)
    print()
    print('The faster reference family, same plants, true chamber B error, max / mean [kPa]:')
    print('| plant | ' + ' | '.join(f'{f} ARC | {f} PID' for f in FAMILY) + ' |')
    print('|---|' + '---|' * (2 * len(FAMILY)))
    with ProcessPoolExecutor(2) as pool:
        for row in pool.map(family_row, sweep.FAR_FROM_DEFAULTS):
            print(row, flush=True)


if __name__ == '__main__':
    main()

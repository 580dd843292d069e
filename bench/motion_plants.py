"""`make motion-plants`: the motion ARC and its comparator (shipped gains) on 100 plants around the reference.

Each plant draws, uniformly and seeded, the moving mass 0.5-5 kg, the Coulomb and static friction
scaled together by 0.5-1.5, the supply 0.4-0.7 MPa absolute and the valve area scale 0.75-1.25;
the controllers are not told. motion_sine runs on each with both of valve A's closed-loop
controllers (chamber B on the shipped ARC), and the true position's max |e_x| is compared with the
motion ARC's on the reference plant: the issue's aims are ARC never unstable, within 3x its
nominal max, ahead of the comparator on at least 90 % of the plants. A run whose max |e_x|
exceeds ``UNSTABLE_M`` or turns non-finite counts as unstable.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from pneumatic_arc.experiment import config, engine, runner, scenario, sweep

ROOT = Path(__file__).resolve().parents[1]
UNSTABLE_M = 0.05
RANGES = {'moving_mass_kg': (0.5, 5.0), 'friction_scale': (0.5, 1.5), 'supply_pressure_pa': (4.0e5, 7.0e5),
          'valve_area_scale': (0.75, 1.25)}


def plants(count: int, seed: int) -> list[dict[str, float]]:
    """``count`` plant changes drawn from :data:`RANGES` (the friction scale applied to both frictions)."""
    rng = np.random.default_rng(seed)
    base = scenario.load(ROOT / 'config' / 'scenarios' / 'motion_sine.yaml').plant
    drawn = []
    for _ in range(count):
        d = {k: float(rng.uniform(lo, hi)) for k, (lo, hi) in RANGES.items()}
        scale = d.pop('friction_scale')
        d['coulomb_friction_n'] = base.coulomb_friction_n * scale
        d['static_friction_n'] = base.static_friction_n * scale
        drawn.append(d)
    return drawn


def max_error(item: tuple[str, dict[str, float]]) -> float:
    """The true max |x - x_d| [m] from metrics.start_s of motion_sine on a changed plant (inf: not finite)."""
    motion, changes = item
    sc = sweep.on_plant(scenario.load(ROOT / 'config' / 'scenarios' / 'motion_sine.yaml'), changes)
    try:
        d = runner.run(sc, 'arc', config=config.load_session('arc', motion), motion=motion).data
    except (ValueError, FloatingPointError):
        return math.inf
    error = np.abs(d['x_true_m'] - d['x_desired_m'])[d['time_s'] >= sc.metrics_start_s]
    return float(np.max(error)) if np.all(np.isfinite(error)) else math.inf


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--plants', type=int, default=100)
    ap.add_argument('--seed', type=int, default=0)
    ap.add_argument('--jobs', type=int, default=2)
    args = ap.parse_args()
    drawn = plants(args.plants, args.seed)
    nominal = max_error(('motion_arc', {}))
    with engine.executor(args.jobs) as run:
        arc = np.array(list(run(max_error, [('motion_arc', d) for d in drawn])))
        pid = np.array(list(run(max_error, [('motion_pid', d) for d in drawn])))
    unstable = {k: int(np.sum(~(v <= UNSTABLE_M))) for k, v in (('arc', arc), ('pid', pid))}
    stable = arc <= UNSTABLE_M
    print(f'motion_sine on {args.plants} plants (seed {args.seed}), true max |e_x|, shipped gains:')
    print('| figure | motion_arc | motion_pid |')
    print('|---|---|---|')
    print(f"| unstable (max \\|e_x\\| > {UNSTABLE_M * 1e3:.0f} mm) | {unstable['arc']} | {unstable['pid']} |")
    for q in (50, 90):
        print(f'| max \\|e_x\\| p{q} [mm] | {np.percentile(arc[stable], q) * 1e3:.3f} | '
              f'{np.percentile(pid[pid <= UNSTABLE_M], q) * 1e3:.3f} |')
    print(f'| max \\|e_x\\| worst [mm] | {np.max(arc) * 1e3:.3f} | {np.max(pid) * 1e3:.3f} |')
    print(f'| within 3x the nominal {nominal * 1e3:.3f} mm | {int(np.sum(arc <= 3 * nominal))} | - |')
    print(f'| ahead (max \\|e_x\\| below the other\'s) | {int(np.sum(arc < pid))} | {int(np.sum(pid < arc))} |')


if __name__ == '__main__':
    main()

"""`make motion-plants`: the motion ARC and its comparator (shipped gains) on 100 plants around the reference.

Each plant draws, uniformly and seeded, the moving mass 0.5-5 kg, the Coulomb and static friction
scaled together by 0.5-1.5, the supply 0.4-0.7 MPa absolute and the valve area scale 0.75-1.25;
the controllers are not told. motion_sine runs on each with both of valve A's closed-loop
controllers (chamber B on the shipped ARC), and the true position's max |e_x| is compared with the
motion ARC's on the reference plant: the issue's aims are ARC never unstable, within 3x its
nominal max, ahead of the comparator on at least 90 % of the plants. The runs are the sweep's
(:func:`pneumatic_arc.experiment.sweep.sweep` on these plants, as ``pneumatic-arc sweep
--controller arc --motion motion_arc motion_pid`` runs its own draw), and so is what counts as
unstable (``sweep.UNSTABLE_M``, ``sweep.UNSTABLE_PA``, or not finite).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from pneumatic_arc.experiment import scenario, sweep

ROOT = Path(__file__).resolve().parents[1]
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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--plants', type=int, default=100)
    ap.add_argument('--seed', type=int, default=0)
    ap.add_argument('--jobs', type=int, default=2)
    args = ap.parse_args()
    drawn = plants(args.plants, args.seed)
    sc = scenario.load(ROOT / 'config' / 'scenarios' / 'motion_sine.yaml')
    motions = sweep.COMPARED['a']
    outcomes = sweep.sweep(sc, len(drawn), jobs=args.jobs, controllers=('arc',), motions=motions, plants=drawn)
    (nominal,) = sweep.sweep(sc, 1, jobs=1, controllers=('arc',), motions=motions[:1], plants=[{}])
    peaks = {m: np.array([o.true_max_x_m if o.stable else math.inf for o in outcomes if o.motion_controller == m])
             for m in motions}
    arc, pid = (peaks[m] for m in motions)
    unstable = {m: int(np.sum(~np.isfinite(peaks[m]))) for m in motions}
    assert nominal.true_max_x_m is not None
    print(f'motion_sine on {args.plants} plants (seed {args.seed}), true max |e_x|, shipped gains:')
    print(f'| figure | {motions[0]} | {motions[1]} |')
    print('|---|---|---|')
    print(f'| unstable (max \\|e_x\\| > {sweep.UNSTABLE_M * 1e3:.0f} mm or max \\|e_p\\| > '
          f'{sweep.UNSTABLE_PA / 1e3:.0f} kPa) | {unstable[motions[0]]} | {unstable[motions[1]]} |')
    for q in (50, 90):
        print(f'| max \\|e_x\\| p{q} [mm] | {np.percentile(arc[np.isfinite(arc)], q) * 1e3:.3f} | '
              f'{np.percentile(pid[np.isfinite(pid)], q) * 1e3:.3f} |')
    print(f'| max \\|e_x\\| worst [mm] | {np.max(arc) * 1e3:.3f} | {np.max(pid) * 1e3:.3f} |')
    print(f'| within 3x the nominal {nominal.true_max_x_m * 1e3:.3f} mm | '
          f'{int(np.sum(arc <= 3 * nominal.true_max_x_m))} | - |')
    print(f'| ahead (max \\|e_x\\| below the other\'s) | {int(np.sum(arc < pid))} | {int(np.sum(pid < arc))} |')


if __name__ == '__main__':
    main()

"""ARC and PID over many plants drawn around a scenario's (in process, in parallel).

Each variant draws, uniformly and seeded: valve area scale 0.75-1.25, supply 0.4-0.7 MPa
absolute, moving mass 1-3 kg, Coulomb friction 10-40 N (static friction kept >= 1.5x Coulomb),
ambient temperature 283-313 K and sensor noise 0.25-1 kPa. A run whose true error exceeds
``UNSTABLE_PA`` or turns non-finite is counted as unstable and left out of the statistics, never
averaged in.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from plant_sim.params import PlantParams
from pneumatic_arc.control import registry
from pneumatic_arc.evaluation.metrics import summarize_scenario
from pneumatic_arc.experiment import engine, runner
from pneumatic_arc.experiment.scenario import Scenario, load

UNSTABLE_PA = 50e3
FAR_FROM_DEFAULTS: dict[str, dict[str, float]] = {
    'defaults': {},
    'valve area -25 %': {'valve_area_scale': 0.75},
    'valve area +25 %': {'valve_area_scale': 1.25},
    'supply 0.4 MPa abs': {'supply_pressure_pa': 4.0e5},
    'supply 0.7 MPa abs': {'supply_pressure_pa': 7.0e5},
    'mass 1 kg': {'moving_mass_kg': 1.0},
    'mass 3 kg, 313 K': {'moving_mass_kg': 3.0, 'ambient_temperature_k': 313.0},
    'bore 32 mm': {'bore_m': 0.032},
}
"""Named plants far from the defaults (the robustness check): `make robustness` and the tests."""
RANGES: dict[str, tuple[float, float]] = {
    'valve_area_scale': (0.75, 1.25),
    'supply_pressure_pa': (4.0e5, 7.0e5),
    'moving_mass_kg': (1.0, 3.0),
    'coulomb_friction_n': (10.0, 40.0),
    'ambient_temperature_k': (283.0, 313.0),
    'pressure_noise_std_pa': (250.0, 1000.0),
}


@dataclass(frozen=True)
class Outcome:
    """One controller on one drawn plant."""

    variant: int
    controller: str
    plant: dict[str, float]
    true_max_pa: float
    true_mean_pa: float
    stable: bool
    scenario: str = ''


def draw_plants(base: PlantParams, count: int, seed: int) -> list[dict[str, float]]:
    """``count`` override sets drawn from RANGES."""
    rng = np.random.default_rng(seed)
    plants = []
    for _ in range(count):
        values = {k: float(rng.uniform(lo, hi)) for k, (lo, hi) in RANGES.items()}
        values['static_friction_n'] = max(base.static_friction_n, 1.5 * values['coulomb_friction_n'])
        plants.append(values)
    return plants


def _run(args: tuple[Scenario, int, str, dict[str, float]]) -> Outcome:
    sc, index, kind, overrides = args
    variant = dataclasses.replace(sc, plant=dataclasses.replace(sc.plant, **overrides))  # type: ignore[arg-type]
    result = runner.run(variant, kind)
    m = summarize_scenario(result.data, sc)
    true = m['true']
    assert isinstance(true, dict)
    peak, mean = float(true['max_abs_error_pa']), float(true['mean_abs_error_pa'])
    stable = math.isfinite(peak) and peak < UNSTABLE_PA
    return Outcome(index, kind, overrides, peak, mean, stable, sc.name)


def sweep(sc: Scenario | Sequence[Scenario], count: int, *, seed: int = 0, jobs: int = 2, cluster: str | None = None,
          progress: Callable[[int], None] | None = None) -> list[Outcome]:
    """Both controllers on ``count`` drawn plants, each plant under every scenario given (a family
    of references on the same plants), on ``jobs`` processes or a Dask ``cluster`` (:mod:`engine`:
    the same outcomes either way); ``progress(runs done)`` after each, in order."""
    scenarios = [sc] if isinstance(sc, Scenario) else list(sc)
    plants = draw_plants(scenarios[0].plant, count, seed)
    work = [(s, i, kind, plant) for s in scenarios for i, plant in enumerate(plants) for kind in registry.names('b')]
    outcomes: list[Outcome] = []
    with engine.executor(jobs, cluster) as run:
        for outcome in run(_run, work):
            outcomes.append(outcome)
            if progress is not None:
                progress(len(outcomes))
    return outcomes


def statistics(outcomes: list[Outcome], controller: str, scenario: str | None = None) -> dict[str, float | int]:
    """Median, 90th percentile and worst of the true errors of the stable runs, and the unstable count
    (of one ``scenario`` of a family, or of all outcomes)."""
    runs = [o for o in outcomes if o.controller == controller and scenario in (None, o.scenario)]
    stable = [o for o in runs if o.stable]
    result: dict[str, float | int] = {'runs': len(runs), 'unstable': len(runs) - len(stable)}
    for key in ('true_max_pa', 'true_mean_pa'):
        values = np.array([getattr(o, key) for o in stable])
        if len(values):
            result[f'{key}_median'] = float(np.median(values))
            result[f'{key}_p90'] = float(np.percentile(values, 90))
            result[f'{key}_worst'] = float(np.max(values))
    return result


def peak_ratios(outcomes: list[Outcome], scenario: str) -> np.ndarray:
    """ARC's true peak error over PID's, plant by plant, for one scenario of a family; a plant where
    ARC is unstable counts as infinity, one where only PID is as zero."""
    by_key = {(o.variant, o.controller): o for o in outcomes if o.scenario == scenario}
    ratios = []
    for (variant, kind), arc in sorted(by_key.items()):
        if kind != 'arc':
            continue
        pid = by_key[(variant, 'pid')]
        ratios.append(math.inf if not arc.stable else 0.0 if not pid.stable else arc.true_max_pa / pid.true_max_pa)
    return np.array(ratios)


def ratio_summary(ratios: np.ndarray) -> dict[str, float]:
    """Median and 90th percentile of the ARC/PID peak ratio and the share of plants where ARC is ahead."""
    return {'arc_over_pid_peak_median': float(np.median(ratios)),
            'arc_over_pid_peak_p90': float(np.percentile(ratios, 90, method='higher')),  # a plant's own ratio
            'arc_ahead_fraction': float(np.mean(ratios < 1.0))}


def on_plant(sc: Scenario, changes: dict[str, float]) -> Scenario:
    """``sc`` on its plant with ``changes`` (the controllers are not told)."""
    return dataclasses.replace(sc, plant=dataclasses.replace(sc.plant, **changes))  # type: ignore[arg-type]


def falling_step(step_scenario: Path, folder: Path) -> Scenario:
    """The step reference scenario turned into a falling step, 400 -> 200 kPa, with the same motion
    (its return strikes chamber A's end stop), written to ``folder``: the nodes read scenarios from files."""
    text = step_scenario.read_text()
    path = folder / 'falling_step.yaml'
    path.write_text(text.replace('initial_pa: 250000.0', 'initial_pa: 400000.0')
                    .replace('final_pa: 350000.0', 'final_pa: 200000.0'))
    return load(path)

"""Controllers over many plants drawn around a scenario's (in process, in parallel).

Each variant draws, uniformly and seeded: valve area scale 0.75-1.25, supply 0.4-0.7 MPa
absolute, moving mass 1-3 kg, Coulomb friction 10-40 N (static friction kept >= 1.5x Coulomb),
ambient temperature 283-313 K and sensor noise 0.25-1 kPa (or a caller's own list of plants).
Every pair of a valve B controller (chamber B's pressure: ARC and PID by default) and a valve A
controller (the carriage: ``open_loop`` by default, or the closed-loop motion controllers) runs on
every plant, as ``simulate --controller B --motion A`` runs it. A run whose true pressure error
exceeds ``UNSTABLE_PA``, whose true position error exceeds ``UNSTABLE_M`` (a closed-loop motion
controller on valve A), or that turns non-finite is counted as unstable and left out of the
statistics, never averaged in. :data:`COMPARED` names what is compared plant by plant: each
valve's ARC against its comparator.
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
from pneumatic_arc.evaluation.motion_metrics import summarize_motion
from pneumatic_arc.experiment import engine, runner
from pneumatic_arc.experiment.scenario import Scenario, load

UNSTABLE_PA = 50e3
UNSTABLE_M = 0.05
"""A true position error beyond this (a tenth of the stroke) is a run that lost the carriage."""
COMPARED: dict[registry.Valve, tuple[str, str]] = {'b': ('arc', 'pid'), 'a': ('motion_arc', 'motion_pid')}
"""Each valve's ARC and its comparator: the pairs whose errors :func:`ratios` takes plant by plant."""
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
    motion_controller: str = runner.DEFAULT_MOTION
    """Valve A's controller (``controller`` is valve B's)."""
    true_max_x_m: float | None = None
    """The true position's max |x - x_d| [m] from ``metrics.start_s`` (None: the run has no position
    reference)."""
    true_mean_x_m: float | None = None

    @property
    def label(self) -> str:
        """The pair of controllers: valve B's alone with the open loop on valve A, else ``B+A``."""
        return label(self.controller, self.motion_controller)


def label(controller: str, motion: str) -> str:
    """How the sweep names a pair of controllers (:attr:`Outcome.label`)."""
    return controller if motion == runner.DEFAULT_MOTION else f'{controller}+{motion}'


def draw_plants(base: PlantParams, count: int, seed: int) -> list[dict[str, float]]:
    """``count`` override sets drawn from RANGES."""
    rng = np.random.default_rng(seed)
    plants = []
    for _ in range(count):
        values = {k: float(rng.uniform(lo, hi)) for k, (lo, hi) in RANGES.items()}
        values['static_friction_n'] = max(base.static_friction_n, 1.5 * values['coulomb_friction_n'])
        plants.append(values)
    return plants


def _run(args: tuple[Scenario, int, str, str, dict[str, float]]) -> Outcome:
    sc, index, kind, motion, overrides = args
    result = runner.run(on_plant(sc, overrides), kind, motion=motion)
    true = summarize_scenario(result.data, sc)['true']
    assert isinstance(true, dict)
    peak, mean = float(true['max_abs_error_pa']), float(true['mean_abs_error_pa'])
    stable = math.isfinite(peak) and peak < UNSTABLE_PA
    position = summarize_motion(result.data, sc)['position'] if registry.spec(motion, 'a').closed_loop_motion else None
    x_peak = x_mean = None
    if position is not None:
        x_peak, x_mean = (float(position['true'][k]) for k in ('max_abs_error_m', 'mean_abs_error_m'))
        stable = stable and math.isfinite(x_peak) and x_peak < UNSTABLE_M
    return Outcome(index, kind, overrides, peak, mean, stable, sc.name, motion, x_peak, x_mean)


def sweep(sc: Scenario | Sequence[Scenario], count: int, *, seed: int = 0, jobs: int = 2, cluster: str | None = None,
          progress: Callable[[int], None] | None = None, controllers: Sequence[str] | None = None,
          motions: Sequence[str] = (runner.DEFAULT_MOTION,),
          plants: Sequence[dict[str, float]] | None = None) -> list[Outcome]:
    """Every pair of ``controllers`` (valve B's; default all of them) and ``motions`` (valve A's) on
    ``count`` drawn plants (or on ``plants``), each plant under every scenario given (a family of
    references on the same plants), on ``jobs`` processes or a Dask ``cluster`` (:mod:`engine`: the
    same outcomes either way); ``progress(runs done)`` after each, in order."""
    scenarios = [sc] if isinstance(sc, Scenario) else list(sc)
    kinds = tuple(controllers) if controllers is not None else registry.names('b')
    for name in kinds:
        registry.spec(name, 'b')
    for name in motions:
        registry.spec(name, 'a')
    drawn = list(plants) if plants is not None else draw_plants(scenarios[0].plant, count, seed)
    work = [(s, i, kind, motion, plant) for s in scenarios for i, plant in enumerate(drawn) for motion in motions
            for kind in kinds]
    outcomes: list[Outcome] = []
    with engine.executor(jobs, cluster) as run:
        for outcome in run(_run, work):
            outcomes.append(outcome)
            if progress is not None:
                progress(len(outcomes))
    return outcomes


def statistics(outcomes: list[Outcome], controller: str, scenario: str | None = None,
               motion: str = runner.DEFAULT_MOTION) -> dict[str, float | int]:
    """Median, 90th percentile and worst of the true errors of the stable runs of ``controller`` on
    valve B with ``motion`` on valve A (the position's where the runs track one), and the unstable
    count (of one ``scenario`` of a family, or of all outcomes)."""
    runs = [o for o in outcomes if o.controller == controller and o.motion_controller == motion
            and scenario in (None, o.scenario)]
    stable = [o for o in runs if o.stable]
    result: dict[str, float | int] = {'runs': len(runs), 'unstable': len(runs) - len(stable)}
    for key in ('true_max_pa', 'true_mean_pa', 'true_max_x_m', 'true_mean_x_m'):
        found = [getattr(o, key) for o in stable if getattr(o, key) is not None]
        if found:
            values = np.array(found)
            result[f'{key}_median'] = float(np.median(values))
            result[f'{key}_p90'] = float(np.percentile(values, 90))
            result[f'{key}_worst'] = float(np.max(values))
    return result


def ratios(outcomes: list[Outcome], scenario: str, first: tuple[str, str], second: tuple[str, str],
           key: str = 'true_max_pa') -> np.ndarray:
    """``first``'s error ``key`` over ``second``'s, plant by plant, for one scenario of a family; each
    a pair (valve B's controller, valve A's). A plant where ``first`` is unstable counts as infinity,
    one where only ``second`` is as zero."""
    by_key = {(o.variant, o.controller, o.motion_controller): o for o in outcomes if o.scenario == scenario}
    found = []
    for (variant, *pair), ahead in sorted(by_key.items()):
        other = by_key.get((variant, *second))
        if tuple(pair) != first or other is None:
            continue
        found.append(math.inf if not ahead.stable else 0.0 if not other.stable
                     else getattr(ahead, key) / getattr(other, key))
    return np.array(found)


def peak_ratios(outcomes: list[Outcome], scenario: str, motion: str = runner.DEFAULT_MOTION) -> np.ndarray:
    """ARC's true peak pressure error over PID's, plant by plant (valve A on ``motion``; :func:`ratios`)."""
    arc, pid = COMPARED['b']
    return ratios(outcomes, scenario, (arc, motion), (pid, motion))


def position_ratios(outcomes: list[Outcome], scenario: str, controller: str) -> np.ndarray:
    """The motion ARC's true peak position error over its comparator's, plant by plant (valve B on
    ``controller``; :func:`ratios`)."""
    arc, pid = COMPARED['a']
    return ratios(outcomes, scenario, (controller, arc), (controller, pid), 'true_max_x_m')


def comparisons(controllers: Sequence[str], motions: Sequence[str]) -> list[tuple[str, str, str, str]]:
    """(quantity, ARC's pair label, its comparator's pair label, valve) of every comparison a sweep of
    these controllers can make: ARC against PID on chamber B's pressure for each of valve A's
    controllers, the motion ARC against its comparator on the position for each of valve B's."""
    found = []
    arc, pid = COMPARED['b']
    if arc in controllers and pid in controllers:
        found += [('pressure', label(arc, m), label(pid, m), 'b') for m in motions]
    arc, pid = COMPARED['a']
    if arc in motions and pid in motions:
        found += [('position', label(c, arc), label(c, pid), 'a') for c in controllers]
    return found


def ratio_summary(ratios: np.ndarray) -> dict[str, float]:
    """Median and 90th percentile of the ARC/comparator peak ratio and the share of plants where ARC is ahead."""
    return {'arc_over_pid_peak_median': float(np.median(ratios)),
            'arc_over_pid_peak_p90': float(np.percentile(ratios, 90, method='higher')),  # a plant's own ratio
            'arc_ahead_fraction': float(np.mean(ratios < 1.0))}


def pair_ratios(outcomes: list[Outcome], scenario: str, quantity: str, ahead: str, behind: str) -> np.ndarray:
    """:func:`ratios` of one of :func:`comparisons` (pair labels)."""
    pairs = {o.label: (o.controller, o.motion_controller) for o in outcomes}
    key = 'true_max_pa' if quantity == 'pressure' else 'true_max_x_m'
    return ratios(outcomes, scenario, pairs[ahead], pairs[behind], key)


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

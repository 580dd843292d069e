"""One gain-tuning procedure for both controllers (same search, same budget, same cost).

Search: evaluation 1 is the code's default parameters; then a third of the budget samples the search
box uniformly in log space; the rest perturbs the best point so far with a Gaussian in log space
whose width shrinks from 0.5 to 0.05 decades. Seeded, so a budget and a seed give one answer.

Cost of a candidate, averaged over the scenarios, on the *true* chamber B pressure (what a
controller can improve; the measured error has the sensor-noise floor on top):
``J = mean|e| + 0.2 max|e| [kPa] + 0.01 TV(u) [V/s]``, the last term a mild price on chattering.
A controller of valve A (``motion_arc``, ``motion_pid``: chamber B then runs the shipped ARC) is
scored the same way on the carriage's true position, ``J = mean|e_x| + 0.2 max|e_x| [mm] + 0.01
TV(u_a) [V/s]``, and where the scenario has point-to-point moves also on how each ends, ``+ 5
mean(final error) + mean(overshoot) [mm]`` over the moves (final error from 0.3 s after the
reference stops, :mod:`pneumatic_arc.evaluation.motion_metrics`): a positioning axis is judged
on where it stops. A run that saturates more than half the time, or yields a non-finite error,
costs infinity.
The candidate's cost is the weighted mean of its runs' J, each run's weight 1 unless the command
weighs a scenario's run on its own plant otherwise (``tune --weight FILE=W``).
Tuning runs use seed ``scenario.seed + 1000`` so the reported runs (the scenario's own seed) see
a noise realisation the tuner never saw. A :class:`Goal` other than :data:`COST` makes the same
search minimise one true figure instead of J, optionally on the scenarios' own seeds: not to tune
(J is what both controllers are tuned on) but to ask how low a figure can go at all
(``bench/aim_bounds.py``). Plant variants (``tune --plant-variant``) add copies of
every scenario on a changed plant, so gains are scored on the nominal rig and on rigs the
controllers are not told about (robust tuning), the same set for both controllers.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from plant_sim.param_spec import ParameterError, with_overrides
from pneumatic_arc.control import registry
from pneumatic_arc.estimation.kalman import KalmanParams
from pneumatic_arc.evaluation.metrics import summarize_scenario
from pneumatic_arc.experiment import config as config_file
from pneumatic_arc.experiment import engine, runner
from pneumatic_arc.experiment import scenario as scenario_file
from pneumatic_arc.experiment.scenario import Scenario

TUNING_SEED_OFFSET = 1000
SEARCH_SPACE: dict[str, dict[str, tuple[float, float]]] = {
    'arc': {'k_p_per_s': (1.0, 500.0), 'k_s1_pa_per_s': (1e2, 1e6), 'eta_pa': (200.0, 1e5),
            'gamma_d_per_s': (1.0, 1e4), 'gamma_d_small_error_ratio': (0.01, 1.0),
            'gamma_d_error_scale_pa': (100.0, 1e4), 'flow_error_bound': (0.01, 0.85),
            'feedforward_lead_s': (1e-4, 1e-2),
            'valve_play_reversal_v': (1e-3, 0.2), 'valve_play_decision_time_constant_s': (1e-4, 1e-2),
            'valve_play_reversal_noise_ratio': (0.01, 10.0), 'process_noise_pa_per_s2': (1e5, 1e8)},
    'pid': {'p': (0.005, 2.0), 'i': (0.01, 500.0), 'i_small_error_ratio': (0.01, 1.0),
            'i_error_scale_pa': (100.0, 1e4), 'd': (1e-6, 0.05),
            'derivative_filter_time_constant_s': (5e-4, 0.2), 'valve_play_reversal_v': (1e-3, 0.2),
            'valve_play_decision_time_constant_s': (1e-4, 1e-2), 'valve_play_reversal_noise_ratio': (0.01, 10.0),
            'process_noise_pa_per_s2': (1e5, 1e8)},
    'motion_arc': {'position_gain_per_s': (3.0, 300.0), 'sliding_gain_n_s_per_m': (3.0, 3000.0),
                   'robust_gain_n': (0.1, 100.0), 'boundary_layer_m_per_s': (1e-4, 0.1),
                   'coupling_pa_per_m': (1e2, 1e8), 'coulomb_adaptation_n_per_m': (1.0, 1e5),
                   'static_adaptation_n_per_m': (1.0, 1e5), 'friction_lead_s': (1e-4, 0.03),
                   'friction_smoothing_m_per_s': (1e-3, 0.05), 'stribeck_velocity_m_per_s': (1e-3, 0.05),
                   'load_adaptation_n_per_m': (10.0, 1e6), 'pressure_k_p_per_s': (1.0, 1000.0),
                   'pressure_k_s1_pa_per_s': (1e2, 1e6), 'pressure_eta_pa': (200.0, 1e5),
                   'pressure_gamma_d_per_s': (1.0, 1e4), 'pressure_flow_error_bound': (0.01, 0.85),
                   'valve_play_reversal_v': (1e-3, 0.2), 'valve_play_decision_time_constant_s': (1e-4, 1e-2),
                   'valve_play_reversal_noise_ratio': (0.01, 10.0), 'chamber_a_process_noise_pa_per_s2': (1e5, 1e8),
                   'jerk_noise_m_per_s3': (1.0, 1e4), 'pressure_lead_s': (1e-4, 1e-2),
                   'rest_dead_zone_m': (1e-6, 1e-4), 'rest_friction_band_m': (1e-6, 1e-3)},
    'motion_pid': {'p_v_per_mm': (0.01, 10.0), 'i_v_per_mm_s': (0.01, 300.0), 'd_v_s_per_mm': (1e-4, 1.0),
                   'a_v_s2_per_mm': (1e-6, 1e-2), 'velocity_feedforward_v_s_per_m': (0.1, 100.0),
                   'acceleration_feedforward_v_s2_per_m': (1e-3, 10.0), 'friction_feedforward_v': (1e-3, 2.0),
                   'static_feedforward_v': (1e-3, 2.0), 'friction_lead_s': (1e-4, 0.03),
                   'friction_smoothing_m_per_s': (1e-3, 0.05), 'stribeck_velocity_m_per_s': (1e-3, 0.05),
                   'derivative_filter_time_constant_s': (1e-4, 0.05), 'dead_band_v': (1e-3, 0.5),
                   'valve_play_reversal_v': (1e-3, 0.2), 'valve_play_decision_time_constant_s': (1e-4, 1e-2),
                   'valve_play_reversal_noise_ratio': (0.01, 10.0), 'jerk_noise_m_per_s3': (1.0, 1e4),
                   'rest_dead_zone_m': (1e-6, 1e-4), 'rest_friction_band_m': (1e-6, 1e-3)},
}
SHIPPED_FAMILY = ('step_moving', 'sine_moving', 'family/fast_sine', 'family/fast_rising_step',
                  'family/fast_falling_step')
"""The scenario files (under config/scenarios/) the shipped gains were tuned on: the two reference
scenarios and three references three times as fast."""
SHIPPED_VARIANTS = ('valve_area_scale=0.75,supply_pressure_pa=4.5e5,moving_mass_kg=3,ambient_temperature_k=283,'
                    'coulomb_friction_n=40,static_friction_n=60,pressure_noise_std_pa=1000',
                    'valve_area_scale=1.25,supply_pressure_pa=7e5,moving_mass_kg=1,ambient_temperature_k=313,'
                    'coulomb_friction_n=10,pressure_noise_std_pa=250')
"""Two corners of the sweep's ranges every scenario also runs on (``tune --plant-variant``)."""
SHIPPED_WEIGHTS = {'step_moving': 6.5, 'sine_moving': 6.5}
"""``tune --weight``: the reference scenarios on their own plant, the runs every result is quoted on,
weigh together as much as the other 13 runs (2 x 6.5 = 13)."""
PLAY_KEYS = ('valve_play_reversal_v', 'valve_play_decision_time_constant_s', 'valve_play_reversal_noise_ratio')
"""The play inverse's searched parameters: searched only where the file inverts a play."""
KALMAN_KEYS = ('process_noise_pa_per_s2', 'chamber_a_process_noise_pa_per_s2', 'jerk_noise_m_per_s3')
"""The estimator's parameters a search may hold (chamber B's filter for valve B's controllers, chamber A's
and the carriage's for valve A's): searched for both controllers of a valve alike, each gets the
Kalman filter that suits it. So is
``valve_play_reversal_v``, where the inverse of the spool's play trades the command's chatter
(TV) against the error (the play itself, ``valve_hysteresis_v``, is measured, not searched)."""


def parse_variant(text: str) -> dict[str, Any]:
    """``KEY=VALUE[,KEY=VALUE]`` of PlantParams fields; values read as YAML 1.2 scalars
    (:func:`pneumatic_arc.assignments.read_value`); ParameterError."""
    from pneumatic_arc.assignments import read_value

    changes: dict[str, Any] = {}
    for item in filter(None, (part.strip() for part in text.split(','))):
        key, sep, value = item.partition('=')
        if not sep or not key.strip():
            msg = f'plant variant {text!r}: write KEY=VALUE[,KEY=VALUE], e.g. valve_area_scale=0.75.'
            raise ParameterError(msg)
        changes[key.strip()] = read_value(value, what=f'plant variant {key.strip()}=')
    if not changes:
        msg = f'plant variant {text!r} changes nothing.'
        raise ParameterError(msg)
    return changes


def with_variants(scenarios: Sequence[Scenario], variants: Sequence[dict[str, Any]]) -> list[Scenario]:
    """The scenarios, then each of them on every varied plant (validated like a scenario file)."""
    out = list(scenarios)
    for changes in variants:
        label = ','.join(f'{k}={v}' for k, v in changes.items())
        for sc in scenarios:
            plant = with_overrides(sc.plant, changes, f'plant variant {label}')
            out.append(dataclasses.replace(sc, name=f'{sc.name} [{label}]', plant=plant))
    return out


def shipped_family(scenario_dir: Path, *, weighted: bool = True) -> tuple[list[Scenario], list[float]]:
    """The runs and weights of the shipped files' tuning (their headers' commands), from the scenario
    files under ``scenario_dir``; ``weighted=False``: every run weight 1 (the cost before weights)."""
    scenarios = with_variants([scenario_file.load(scenario_dir / f'{name}.yaml') for name in SHIPPED_FAMILY],
                              [parse_variant(text) for text in SHIPPED_VARIANTS])
    weighed = {i: SHIPPED_WEIGHTS[n] for i, n in enumerate(SHIPPED_FAMILY) if weighted and n in SHIPPED_WEIGHTS}
    return scenarios, weights_of(scenarios, weighed)


@dataclass(frozen=True)
class Trial:
    """One evaluated candidate."""

    values: dict[str, float]
    cost: float


@dataclass(frozen=True)
class Goal:
    """What a search minimises, run by run: ``'cost'`` (J, module docstring), ``'true_mean'`` or
    ``'true_peak'`` (the true error's mean or peak [kPa], nothing else), or ``'aims'``: the largest
    of true mean / limit, true peak / limit and TV / limit, with one (true mean [kPa], true peak
    [kPa], TV(u) [V/s]) of ``limits`` for each run (below 1: the run stays inside all three). Each run
    on seed ``scenario.seed + seed_offset`` (0: the seed every result is quoted on). The candidate's
    figure is the runs' weighted mean, for ``'aims'`` their largest."""

    figure: Literal['cost', 'true_mean', 'true_peak', 'aims'] = 'cost'
    seed_offset: int = TUNING_SEED_OFFSET
    limits: tuple[tuple[float, float, float], ...] = ()


COST = Goal()
"""The tuner's goal: J on the tuning seeds."""


FINAL_ERROR_WEIGHT = 5.0
"""The weight of a move's final error [mm] in a valve A controller's cost (its overshoot weighs 1)."""
VALVE_B_PARTNER = 'arc'
"""Chamber B's controller while a controller of valve A is tuned (its shipped file, config/arc.yaml)."""


def session_of(kind: str) -> tuple[str, str]:
    """(valve B's controller, valve A's) of a run that scores ``kind``."""
    spec = registry.spec(kind)
    return (kind, runner.DEFAULT_MOTION) if spec.valve == 'b' else (VALVE_B_PARTNER, kind)


def base_config(kind: str, path: Path) -> config_file.ControllerConfig:
    """What a search of ``kind`` reads from its file ``path``: for a controller of valve A, chamber B's
    partner's shipped file first, then ``path`` (as a session gives the nodes both)."""
    if registry.spec(kind).valve == 'b':
        return config_file.load(path)
    return config_file.load_files([config_file.session_file(VALVE_B_PARTNER), path])


def _position_cost(result: runner.RunResult) -> float:
    """J of a run of a controller of valve A on the true position (module docstring)."""
    from pneumatic_arc.evaluation.motion_metrics import position_summary

    m = position_summary(result.data, result.scenario)
    true = m['true']
    mean, peak, tv, saturated = true['mean_abs_error_m'], true['max_abs_error_m'], m['control_tv_v_per_s'], \
        m['saturated_fraction']
    ends = [(mv['final_error_m'], mv['overshoot_m']) for mv in m['moves']]
    figures = [mean, peak, tv, *(v for pair in ends for v in pair)]
    if not all(isinstance(v, float) and math.isfinite(v) for v in figures) or saturated > 0.5:
        return math.inf
    cost = mean * 1000.0 + 0.2 * peak * 1000.0 + 0.01 * tv
    if ends:
        finals, overshoots = zip(*ends, strict=True)
        cost += 1000.0 * (FINAL_ERROR_WEIGHT * float(np.mean(finals)) + float(np.mean(overshoots)))
    return cost


def cost_of(result: runner.RunResult, figure: str = 'cost', limits: tuple[float, float, float] | None = None) -> float:
    """J of one run (see module docstring), or the figure ``figure`` of :class:`Goal` (``limits``
    for ``'aims'``); infinity for a run that saturates more than half the time or yields a
    non-finite figure."""
    if registry.spec(result.motion_controller).closed_loop_motion and figure == 'cost':
        return _position_cost(result)
    sc = result.scenario
    m = summarize_scenario(result.data, sc)
    true = m['true']
    assert isinstance(true, dict)
    mean, peak, tv = true['mean_abs_error_pa'], true['max_abs_error_pa'], m['control_tv_v_per_s']
    saturated = m['saturated_fraction']
    assert isinstance(saturated, float) and isinstance(tv, float)
    if not all(math.isfinite(v) for v in (mean, peak, tv)) or saturated > 0.5:
        return math.inf
    if figure == 'true_mean':
        return mean / 1000.0
    if figure == 'true_peak':
        return peak / 1000.0
    if figure == 'aims':
        assert limits is not None, "figure 'aims' needs the run's limits"
        return max(mean / 1000.0 / limits[0], peak / 1000.0 / limits[1], tv / limits[2])
    return mean / 1000.0 + 0.2 * peak / 1000.0 + 0.01 * tv


Work = tuple[str, list[Scenario], config_file.ControllerConfig, dict[str, float], list[float]]
"""One candidate for a worker: controller, scenarios, base file, searched values, the runs' weights."""


def evaluate(args: Work, goal: Goal = COST) -> float:
    """Weighted mean cost of one candidate over the scenarios (a process-pool worker), or of the
    figure another ``goal`` names."""
    kind, scenarios, base, values, weights = args
    if goal.figure == 'aims' and len(goal.limits) != len(scenarios):
        msg = f"Goal 'aims' needs one limit triple a run: {len(goal.limits)} for {len(scenarios)} runs."
        raise ValueError(msg)
    cfg = apply(base, kind, values)
    valve_b, valve_a = session_of(kind)
    costs = []
    for i, sc in enumerate(scenarios):
        try:
            result = runner.run(sc, valve_b, seed=sc.seed + goal.seed_offset, config=cfg, motion=valve_a)
        except (ValueError, FloatingPointError):
            return math.inf
        costs.append(cost_of(result, goal.figure, goal.limits[i] if goal.limits else None))
    return max(costs) if goal.figure == 'aims' else float(np.average(costs, weights=weights))


SCORED_PERIODS_MIN = 2
"""Periods from metrics.start_s a run needs to be scored: TV(u) is a difference of two commands."""


def scored_periods(sc: Scenario) -> int:
    """Periods of a run of ``sc`` that its metrics window holds (t = k T >= metrics.start_s)."""
    first = math.ceil(sc.metrics_start_s * sc.control_rate_hz - 1e-9)
    return max(0, sc.steps - first)


def check_scorable(scenarios: Sequence[Scenario]) -> None:
    """ParameterError naming the first scenario whose runs cannot be scored (every candidate would
    cost infinity): fewer than :data:`SCORED_PERIODS_MIN` periods in its metrics window."""
    for sc in scenarios:
        if scored_periods(sc) < SCORED_PERIODS_MIN:
            msg = (f'{sc.path}: tune scores a run on at least {SCORED_PERIODS_MIN} periods from metrics.start_s '
                   f'(TV of the command), this one has {scored_periods(sc)}: lengthen duration or lower '
                   'metrics.start_s.')
            raise ParameterError(msg)


def weights_of(scenarios: Sequence[Scenario], weighed: dict[int, float] | None) -> list[float]:
    """Each run's weight in the cost: ``weighed[i]`` for the ``i``-th scenario as given (on its own
    plant; :func:`with_variants` puts those first), 1 for every other run."""
    weighed = weighed or {}
    if any(not (math.isfinite(w) and w > 0.0) for w in weighed.values()):
        msg = f'a weight must be a positive number, not {min(weighed.values())}.'
        raise ParameterError(msg)
    return [weighed.get(i, 1.0) for i in range(len(scenarios))]


def search_space(kind: str, cfg: config_file.ControllerConfig) -> dict[str, tuple[float, float]]:
    """The box searched for ``kind`` starting from ``cfg``: :data:`SEARCH_SPACE`, without
    the play inverse's parameters (:data:`PLAY_KEYS`) where the file inverts no play
    (``valve_hysteresis_v`` = 0), so a file without it is searched exactly as before the inverse
    existed."""
    space = dict(SEARCH_SPACE[kind])
    if getattr(cfg.controller(kind), 'valve_hysteresis_v', 0.0) <= 0.0:
        for key in PLAY_KEYS:
            del space[key]
    return space


def config_in_box(kind: str, cfg: config_file.ControllerConfig) -> dict[str, float]:
    """The searched parameters as ``cfg`` has them, clipped into the box: the start of a search that
    goes on from a parameter file's gains (``tune --from-config``)."""
    return _in_box(search_space(kind, cfg), cfg.controller(kind), cfg.kalman)


def defaults_in_box(kind: str, cfg: config_file.ControllerConfig) -> dict[str, float]:
    """The code's defaults of the parameters searched from ``cfg``, clipped into the box: every
    search's first candidate (it never depends on the gains of the file it will overwrite)."""
    return _in_box(search_space(kind, cfg), registry.spec(kind).params(), KalmanParams())


def _in_box(space: dict[str, tuple[float, float]], controller: Any, kalman: KalmanParams) -> dict[str, float]:
    current: dict[str, Any] = {**dataclasses.asdict(controller), **dataclasses.asdict(kalman)}
    return {n: min(max(float(current[n]), lo), hi) for n, (lo, hi) in space.items()}


def log_box(space: dict[str, tuple[float, float]]) -> tuple[list[str], np.ndarray, np.ndarray]:
    """(names, log10 lower bounds, log10 upper bounds) of a search box: the space the samplers step in."""
    names = list(space)
    return names, np.log10([space[n][0] for n in names]), np.log10([space[n][1] for n in names])


def values_at(names: Sequence[str], point: np.ndarray) -> dict[str, float]:
    """The candidate at a point of the log box, each value to six significant digits (as it is recorded)."""
    return {n: float(f'{10.0 ** v:.6g}') for n, v in zip(names, point, strict=True)}


def score(run: engine.Map[Work, float], kind: str, scenarios: Sequence[Scenario], cfg: config_file.ControllerConfig,
          runs_weights: list[float], candidates: list[dict[str, float]], trials: list[Trial],
          progress: Callable[[int, Trial, Trial], None] | None) -> list[Trial]:
    """Evaluate ``candidates`` through ``run`` (:func:`engine.executor`), append their trials to
    ``trials`` in order, report each to ``progress``; returns the new trials."""
    work: list[Work] = [(kind, list(scenarios), cfg, v, runs_weights) for v in candidates]
    scored = [Trial(v, c) for v, c in zip(candidates, run(evaluate, work), strict=True)]
    for trial in scored:
        trials.append(trial)
        if progress is not None:
            progress(len(trials), trial, min(trials, key=lambda tr: tr.cost))
    return scored


def tune(kind: str, scenarios: Sequence[Scenario], cfg: config_file.ControllerConfig, *, budget: int, seed: int = 0,
         jobs: int = 1, cluster: str | None = None, weights: Sequence[float] | None = None,
         progress: Callable[[int, Trial, Trial], None] | None = None) -> list[Trial]:
    """Run the search on ``jobs`` processes or a Dask ``cluster`` (:mod:`engine`: one answer either
    way); returns every trial in order (the best is ``min(trials, key=cost)``). ``weights``: one per
    scenario (default all 1, :func:`weights_of`)."""
    runs_weights = list(weights) if weights is not None else [1.0] * len(scenarios)
    names, lo, hi = log_box(search_space(kind, cfg))
    start = np.log10(list(defaults_in_box(kind, cfg).values()))
    rng = np.random.default_rng(seed)
    trials: list[Trial] = []
    explore = max(1, budget // 3)
    batch = max(1, jobs)

    def candidate(index: int) -> np.ndarray:
        if index == 0:
            return start
        if index <= explore or not trials:
            return rng.uniform(lo, hi)
        best = min(trials, key=lambda tr: tr.cost)
        centre = np.log10([best.values[n] for n in names])
        frac = (index - explore) / max(1, budget - explore)
        width = 0.5 * (0.1 ** frac)
        return np.clip(centre + rng.normal(0.0, width, len(names)), lo, hi)

    with engine.executor(jobs, cluster) as run:
        index = 0
        while index < budget:
            points = [candidate(i) for i in range(index, min(budget, index + batch))]
            score(run, kind, scenarios, cfg, runs_weights, [values_at(names, p) for p in points], trials, progress)
            index += len(points)
    return trials


def apply(cfg: config_file.ControllerConfig, kind: str, values: dict[str, float]) -> config_file.ControllerConfig:
    """``cfg`` with the tuned values put into the controller's section."""
    own: dict[str, Any] = {k: v for k, v in values.items() if k not in KALMAN_KEYS}
    kalman: dict[str, Any] = {k: v for k, v in values.items() if k in KALMAN_KEYS}
    cfg = dataclasses.replace(cfg, kalman=dataclasses.replace(cfg.kalman, **kalman))
    return cfg.with_controller(kind, dataclasses.replace(cfg.controller(kind), **own))

"""The in-process runner: plant, Kalman filters, references and a controller per valve in a loop.

Each control period k, in this order (the nodes follow the same order through their topics):
sample the sensors; update the Kalman filters (chamber B, supply, chamber A, the carriage); sample the references
(chamber B's pressure, the motion); compute valve A's command; compute valve B's command;
integrate the plant over the period. Which controller drives each valve is a name of the
registry (:mod:`pneumatic_arc.control.registry`): ``arc`` or ``pid`` for valve B, ``open_loop``
for valve A.
"""

from __future__ import annotations

import dataclasses
import difflib
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from plant_sim.param_spec import ParameterError, with_overrides
from plant_sim.plant import Plant, PlantMeasurement
from pneumatic_arc.control import period_inputs as pi
from pneumatic_arc.control import registry
from pneumatic_arc.control.area_map import AreaMap
from pneumatic_arc.control.chamber_model import ChamberModel
from pneumatic_arc.control.flow_model import FlowModelParams
from pneumatic_arc.control.low_pass import weight as low_pass_weight
from pneumatic_arc.control.stiffness import filtered_difference, stiffness_reference
from pneumatic_arc.estimation.carriage_kalman import CarriageKalman
from pneumatic_arc.estimation.chamber_rate import ChamberRate
from pneumatic_arc.estimation.kalman import KalmanParams, PressureKalman
from pneumatic_arc.experiment import closed_loop, footprint
from pneumatic_arc.experiment import config as config_file
from pneumatic_arc.experiment.closed_loop import COLUMNS
from pneumatic_arc.experiment.motion import MotionReference, check_controller, make_motion
from pneumatic_arc.experiment.scenario import Scenario, ScenarioError
from pneumatic_arc.experiment.trajectories import Reference, StiffnessReference, kind_of, tables

DEFAULT_MOTION = registry.OPEN_LOOP
"""Valve A's controller when none is named: the open loop."""


@dataclass
class RunResult:
    """Time series of one run (one row per control period) and what produced it."""

    scenario: Scenario
    controller: str
    """Valve B's controller (a registry name)."""
    seed: int
    data: dict[str, np.ndarray]
    wall_time_s: float
    """The loop's wall time: set-up (files, plant, filters, loading the compiled loop) is not in it."""
    params: dict[str, object] = field(default_factory=dict)
    motion_controller: str = DEFAULT_MOTION
    """Valve A's controller (a registry name)."""
    startup_s: float = 0.0
    """The set-up's wall time: reading files, building the plant and filters, and loading the compiled
    loop from numba's cache, or compiling it where the cache holds none for these sources."""

    @property
    def sim_time_s(self) -> float:
        """Simulated duration [s]."""
        return float(self.scenario.steps * self.scenario.period_s)


OVERRIDE_OPTIONS: dict[registry.Valve, str] = {'b': '--set', 'a': '--set-motion'}
"""The command-line option that overrides a parameter of each valve's controller for one run."""


def check_override_names(names: list[str], valve: registry.Valve, controller: str, other: str,
                         also: tuple[str, ...] = (), also_node: str = '') -> None:
    """ParameterError for the first of ``names`` that is no parameter of ``controller`` (valve
    ``valve``'s) or of ``also`` (``also_node``'s, which the same option reaches): the sentence names
    the node, and the option that takes the name where it is a parameter of the other valve's
    controller ``other``."""
    spec, spec_other = registry.spec(controller, valve), registry.spec(other)
    own = {f.name for f in dataclasses.fields(spec.params)} | set(also)
    theirs = {f.name for f in dataclasses.fields(spec_other.params)} - own
    option = OVERRIDE_OPTIONS[valve]
    for name in names:
        if name in own:
            continue
        nodes = f'{also_node} or {spec.node}' if also_node else spec.node
        if name in theirs:
            msg = (f"{option} {name}: not a parameter of {nodes} (valve {valve.upper()}'s {controller}); it is one "
                   f"of {spec_other.node} (valve {spec_other.valve.upper()}'s {other}): give it with "
                   f'{OVERRIDE_OPTIONS[spec_other.valve]} {name}=VALUE.')
        else:
            near = difflib.get_close_matches(name, sorted(own), n=3, cutoff=0.6)
            hint = f"nearest: {', '.join(near)}" if near else f"known: {', '.join(sorted(own))}"
            msg = f"{option} {name}: not a parameter of {nodes} (valve {valve.upper()}'s {controller}; {hint})."
        raise ParameterError(msg)


def motion_params(motion: str, config: config_file.ControllerConfig, extra: dict[str, object] | None = None) -> Any:
    """Valve A's controller's parameters: file values, then ``extra`` (``--set-motion``)."""
    try:
        return with_overrides(config.controller(motion), extra or {}, OVERRIDE_OPTIONS['a'])
    except ParameterError as exc:
        raise ScenarioError(str(exc)) from None


def controller_params(kind: str, scenario: Scenario, base: config_file.ControllerConfig,
                      extra: dict[str, object] | None = None) -> Any:
    """Valve B's controller's parameters: file values, then scenario overrides, then ``extra``."""
    params = base.controller(registry.spec(kind, 'b').name)
    try:
        params = with_overrides(params, dict(scenario.controller_overrides), f'{scenario.path}: controller')
        return with_overrides(params, extra or {}, 'override')
    except ParameterError as exc:
        raise ScenarioError(str(exc)) from None


def _models_of(config: config_file.ControllerConfig, section: str, area_map: AreaMap,
               model: FlowModelParams) -> tuple[AreaMap, FlowModelParams]:
    """The area map and flow model of a section's node: the files its section names, else the run's."""
    map_file = config.model_file(section, 'area_map_file')
    flow_file = config.model_file(section, 'flow_model_file')
    return (AreaMap.load(map_file) if map_file is not None else area_map,
            config_file.flow_model(flow_file) if flow_file is not None else model)


@dataclass
class _Chain:
    """What a run steps: the filters, the references and a core controller per valve with its entry."""

    kal_b: PressureKalman
    kal_s: PressureKalman
    kal_a: PressureKalman
    carriage: CarriageKalman
    kalman: KalmanParams
    rate: ChamberRate
    """The model's rates (where the filters are driven by the model) and the chamber's geometry."""
    reference: Reference
    motion: MotionReference
    reference_state: np.ndarray
    """A stiffness reference's low-passed pressure difference
    (:func:`~pneumatic_arc.control.stiffness.filtered_difference`)."""
    valves: tuple[tuple[registry.ControllerSpec, Any], tuple[registry.ControllerSpec, Any]]
    """(entry, core controller) of valve A, then valve B."""


def run(scenario: Scenario, controller: str, *, seed: int | None = None,
        config: config_file.ControllerConfig | None = None, area_map: AreaMap | None = None,
        overrides: dict[str, object] | None = None, model: FlowModelParams | None = None,
        motion_overrides: dict[str, object] | None = None,
        progress: Callable[[float], None] | None = None,
        plant_factory: Callable[..., Plant] = Plant, compiled: bool = True, motion: str = DEFAULT_MOTION) -> RunResult:
    """Run ``scenario`` with ``controller`` on valve B and ``motion`` on valve A in process;
    deterministic for a seed. The loop is compiled (:mod:`~pneumatic_arc.experiment.closed_loop`)
    unless ``compiled`` is false or the plant is not :class:`Plant`; both loops give the same table
    bit for bit. A run that would not fit in the memory free now is refused before it starts
    (:class:`footprint.FootprintError`)."""
    entered = time.perf_counter()
    spec_b, spec_a = registry.spec(controller, 'b'), registry.spec(motion, 'a')
    check_controller(scenario, motion)
    footprint.check(scenario, footprint.runner_need('the in-process run'))
    cfg = config if config is not None else config_file.load_session(controller, motion)
    amap = area_map if area_map is not None else AreaMap.load(config_file.DEFAULT_AREA_MAP)
    flow = model if model is not None else config_file.flow_model()
    models = {section: _models_of(cfg, section, amap, flow)
              for section in (spec_a.section, spec_b.section, config_file.ESTIMATOR)}
    seed = scenario.seed if seed is None else seed
    params = controller_params(controller, scenario, cfg, overrides)
    params_a = motion_params(motion, cfg, motion_overrides)
    period = scenario.period_s
    reference = scenario.reference()
    plant = plant_factory(scenario.plant, seed=seed, initial_pressure_b_pa=initial_pressure_b(scenario, reference))
    motion_reference = make_motion(scenario)
    context = registry.ControlContext(ChamberModel.from_plant(scenario.plant), amap, flow, period,
                                      motion_reference.limits_m)
    context_a, context_b = (dataclasses.replace(context, area_map=models[s.section][0], model=models[s.section][1])
                            for s in (spec_a, spec_b))
    first = plant.measure()
    k = cfg.kalman
    chain = _Chain(PressureKalman(period, k, first.pressure_b_pa), PressureKalman(period, k, first.supply_pressure_pa),
                   PressureKalman(period, k.chamber_a(), first.pressure_a_pa),
                   CarriageKalman(period, k.position_noise_m, k.velocity_noise_m_per_s, k.jerk_noise_m_per_s3,
                                  first.position_m, first.velocity_m_per_s), k,
                   ChamberRate(context.chamber, *models[config_file.ESTIMATOR]),
                   reference, motion_reference, np.full(1, np.nan),
                   ((spec_a, spec_a.build(params_a, context_a)), (spec_b, spec_b.build(params, context_b))))
    n = scenario.steps
    table = closed_loop.empty_table(n)
    compiled = compiled and plant_factory is Plant
    if compiled:  # no period: loads the compiled loop from numba's cache (start-up, like the files)
        closed_loop.run_periods(_loop_state(dataclasses.replace(scenario, duration_s=scenario.period_s),
                                            plant, first, chain), table, 0, 0, period)
    started = time.perf_counter()
    if compiled:
        loop = _loop_state(scenario, plant, first, chain)
        chunk = max(1, n // 20) if progress is not None else n
        for start in range(0, n, chunk):
            closed_loop.run_periods(loop, table, start, min(n, start + chunk), period)
            if progress is not None:
                progress(min(n, start + chunk) / n)
    else:
        _interpreted_loop(table, scenario, plant, first, chain, progress)
    wall = time.perf_counter() - started
    out = {name: np.ascontiguousarray(table[:, i]) for i, name in enumerate(COLUMNS)}
    return RunResult(scenario, controller, seed, out, wall, params={'controller': params, 'kalman': cfg.kalman},
                     motion_controller=motion, startup_s=started - entered)


def initial_pressure_b(scenario: Scenario, reference: Reference) -> float:
    """Chamber B's pressure at the start where the plant gives none: the reference at t = 0, or, for a
    stiffness, the pressure that gives its first value with chamber A and the carriage as they start."""
    value, _ = reference.sample(0.0)
    if not isinstance(reference, StiffnessReference):
        return value
    p, chamber = scenario.plant, ChamberModel.from_plant(scenario.plant)
    # chamber A's start against chamber B's: the difference is the unknown, k_d = n A^2 (p_a/V_a + p_b/V_b) for p_b
    area, x = chamber.piston_area_m2, p.initial_position_m
    v_a, v_b = chamber.volume_a_m3(x), chamber.volume_b_m3(x)
    p_b = v_b * (value / (reference.polytropic_index * area * area) - p.initial_pressure_a_pa / v_a)
    return float(min(max(p_b, 0.5 * p.ambient_pressure_pa), p.supply_pressure_pa))


def _loop_state(scenario: Scenario, plant: Plant, first: PlantMeasurement, chain: _Chain) -> closed_loop.LoopState:
    """The compiled loop's arrays: the objects' own state, and what depends on time alone worked
    out by the same objects the interpreted loop asks period by period."""
    n, period, p = scenario.steps, scenario.period_s, plant.params
    # the plant's generator after the first sample, in the order its samples would draw them
    noise = plant.noise.take_array(5 * (n - 1))
    first_sample = np.array([first.pressure_a_pa, first.pressure_b_pa, first.supply_pressure_pa, first.position_m,
                             first.velocity_m_per_s])
    steps = plant.steps_for(period)
    (spec_a, ctrl_a), (spec_b, ctrl_b) = chain.valves
    ref_times, ref_pressures = tables(chain.reference)
    rate = chain.rate
    return closed_loop.LoopState(
        plant.state, plant.held, plant.packed, plant.segments, p.valve_hysteresis_enabled, p.valve_hysteresis_v,
        period / steps, steps, p.integrator == 'exponential', plant.sensors, first_sample, noise, chain.kal_b.state,
        chain.kal_s.state, chain.kal_b.constants, chain.kal_s.constants, chain.kalman.model_input,
        chain.kal_a.state, chain.kal_a.constants, chain.kalman.chamber_a_model_input, chain.carriage.state,
        chain.carriage.constants,
        rate.constants, rate.grid,
        np.full(4, np.nan), kind_of(chain.reference), chain.reference.constants(), ref_times,
        ref_pressures, chain.reference_state, ctrl_b.lead_step(0, period, 10**9), chain.motion,
        chain.motion.voltages(np.arange(n) * period),
        closed_loop.valve_loop(spec_a, ctrl_a), closed_loop.valve_loop(spec_b, ctrl_b), n)


def _interpreted_loop(table: np.ndarray, scenario: Scenario, plant: Plant, first: PlantMeasurement, chain: _Chain,
                      progress: Callable[[float], None] | None) -> None:
    """The loop in Python, period by period: for a plant other than :class:`Plant` (the bench's
    solve_ivp plant) and as the compiled loop's reference (``compiled=False``)."""
    n, period = scenario.steps, scenario.period_s
    meas = first
    report_every = max(1, n // 20)
    last = (np.nan, np.nan, np.nan, np.nan)  # valve B's voltage, x and x' measured, valve A's voltage, last period
    kal_b, kal_s, rate, kal_a = chain.kal_b, chain.kal_s, chain.rate, chain.kal_a
    _, (_, ctrl_b) = chain.valves
    columns = {spec.name: registry.output_columns(spec, COLUMNS) for spec, _ in chain.valves}
    out = np.empty(registry.N_OUTPUT_MAX)
    inp = pi.empty()
    for k in range(n):
        t = k * period
        if k:
            meas = plant.measure()
        truth = plant.truth()
        # the model's rate over the period that just ended, from the estimates at its start
        f = rate(last[0], kal_b.pressure_pa, kal_s.pressure_pa, last[1], last[2]) if k and chain.kalman.model_input \
            else 0.0
        f_a = rate.chamber_a(last[3], kal_a.pressure_pa, kal_s.pressure_pa, last[1], last[2]) \
            if k and chain.kalman.chamber_a_model_input else 0.0
        p_b, dp_b = kal_b.update(meas.pressure_b_pa, f)
        p_s, _ = kal_s.update(meas.supply_pressure_pa)
        p_a, dp_a = kal_a.update(meas.pressure_a_pa, f_a)
        x_e, v_e, a_e = chain.carriage.update(meas.position_m, meas.velocity_m_per_s)
        p_d, dp_d = chain.reference.sample(t)
        lead = ctrl_b.lead_step(k, period, n - 1)
        dp_ff = dp_d if lead == k else chain.reference.sample(lead * period)[1]
        k_d = np.nan
        if isinstance(chain.reference, StiffnessReference):
            k_d, dk_d, dk_ff = p_d, dp_d, dp_ff
            n_index, lowest = chain.reference.polytropic_index, 0.5 * scenario.plant.ambient_pressure_pa
            d, dd = filtered_difference(chain.reference_state, p_a - p_b,
                                        low_pass_weight(chain.reference.difference_time_constant_s, period), period)
            p_d, dp_d = stiffness_reference(n_index, rate.constants, k_d, dk_d, d, dd, x_e, v_e, lowest, p_s)
            dp_ff = dp_d if lead == k else stiffness_reference(n_index, rate.constants, k_d, dk_ff, d, dd, x_e,
                                                               v_e, lowest, p_s)[1]
        x_d, v_d, a_d, j_d, active = chain.motion.sample(t)
        inp[:pi.P_B] = (meas.pressure_a_pa, meas.pressure_b_pa, meas.supply_pressure_pa, meas.position_m,
                        meas.velocity_m_per_s)
        inp[pi.P_B], inp[pi.DP_B], inp[pi.P_S], inp[pi.P_A], inp[pi.DP_A] = p_b, dp_b, p_s, p_a, dp_a
        inp[pi.X], inp[pi.V], inp[pi.A] = x_e, v_e, a_e
        inp[pi.P_D], inp[pi.DP_D], inp[pi.DP_FF] = p_d, dp_d, dp_ff
        inp[pi.X_D:pi.MOTION_ACTIVE + 1] = (x_d, v_d, a_d, j_d, chain.motion.voltage(t), float(active))
        row = table[k]
        row[:closed_loop.BASE_COLUMNS.index('u_a_v')] = (
            t, meas.pressure_b_pa, truth.pressure_b_pa, p_b, dp_b, p_d, dp_d, meas.pressure_a_pa, truth.pressure_a_pa,
            meas.supply_pressure_pa, truth.supply_pressure_pa, p_s, truth.position_m, meas.position_m,
            truth.velocity_m_per_s, meas.velocity_m_per_s, x_d)
        u = []
        for spec, ctrl in chain.valves:
            registry.step(spec.code, *registry.arrays(ctrl), inp, out)
            u.append(float(out[0]))
            for i, j in enumerate(columns[spec.name]):
                if j >= 0:
                    row[j] = out[i]
        row[closed_loop.TEMPERATURE_B:closed_loop.TEMPERATURE_B + 2] = truth.temperature_b_k, kal_b.innovation_pa
        row[closed_loop.P_A_ESTIMATE:closed_loop.P_A_ESTIMATE + 6] = p_a, dp_a, x_e, v_e, a_e, k_d
        last = (u[1], meas.position_m, meas.velocity_m_per_s, u[0])
        plant.step(u[0], u[1], period)
        if progress is not None and (k + 1) % report_every == 0:
            progress((k + 1) / n)

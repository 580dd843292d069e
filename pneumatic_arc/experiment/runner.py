"""The in-process runner: plant, Kalman filters, reference, motion and one controller in a loop.

Each control period k, in this order (the nodes follow the same order through their topics):
sample the sensors; update the Kalman filters (chamber B, supply); sample the reference; compute
valve A's open-loop command; compute valve B's command; integrate the plant over the period.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from plant_sim.param_spec import ParameterError, with_overrides
from plant_sim.plant import Plant, PlantMeasurement
from pneumatic_arc.control.arc import ArcController, ArcParams
from pneumatic_arc.control.area_map import AreaMap
from pneumatic_arc.control.chamber_model import ChamberModel
from pneumatic_arc.control.flow_model import FlowModelParams
from pneumatic_arc.control.pid import PidController, PidParams
from pneumatic_arc.estimation.chamber_rate import ChamberRate
from pneumatic_arc.estimation.kalman import PressureKalman
from pneumatic_arc.experiment import closed_loop, footprint
from pneumatic_arc.experiment import config as config_file
from pneumatic_arc.experiment.closed_loop import COLUMNS
from pneumatic_arc.experiment.motion import BackAndForthMotion, CsvMotion, Motion, NoMotion
from pneumatic_arc.experiment.motion import plan as motion_plan
from pneumatic_arc.experiment.scenario import Scenario, ScenarioError
from pneumatic_arc.experiment.trajectories import Reference, TrajectoryError, kind_of, read_table, tables

ControllerKind = Literal['arc', 'pid']


@dataclass
class RunResult:
    """Time series of one run (one row per control period) and what produced it."""

    scenario: Scenario
    controller: ControllerKind
    seed: int
    data: dict[str, np.ndarray]
    wall_time_s: float
    """The loop's wall time: set-up (files, plant, filters, loading the compiled loop) is not in it."""
    params: dict[str, object] = field(default_factory=dict)

    @property
    def sim_time_s(self) -> float:
        """Simulated duration [s]."""
        return float(self.scenario.steps * self.scenario.period_s)


def make_motion(scenario: Scenario, chamber: ChamberModel, area_map: AreaMap, model: FlowModelParams) -> Motion:
    """Chamber A's open-loop motion generator for the scenario."""
    spec = scenario.motion_spec
    if spec['type'] == 'none':
        return NoMotion()
    if spec['type'] == 'back_and_forth':
        return BackAndForthMotion(float(spec['start_s']), float(spec['end_s']), float(spec['travel_m']),
                                  scenario.plant.initial_position_m, chamber, area_map, model)
    try:
        times, volts = read_table(scenario.path.parent / spec['path'], ('time_s', 'voltage_v'), lo=0.0, hi=10.0)
    except TrajectoryError as exc:
        msg = f'{scenario.path}: motion.path: {exc}'
        raise ScenarioError(msg) from None
    return CsvMotion(times, volts)


def controller_params(kind: ControllerKind, scenario: Scenario, base: config_file.ControllerConfig,
                      extra: dict[str, object] | None = None) -> ArcParams | PidParams:
    """The selected controller's parameters: file values, then scenario overrides, then ``extra``."""
    params: ArcParams | PidParams = base.arc if kind == 'arc' else base.pid
    try:
        params = with_overrides(params, dict(scenario.controller_overrides), f'{scenario.path}: controller')
        return with_overrides(params, extra or {}, 'override')
    except ParameterError as exc:
        raise ScenarioError(str(exc)) from None


def run(scenario: Scenario, controller: ControllerKind, *, seed: int | None = None,
        config: config_file.ControllerConfig | None = None, area_map: AreaMap | None = None,
        overrides: dict[str, object] | None = None, model: FlowModelParams | None = None,
        progress: Callable[[float], None] | None = None,
        plant_factory: Callable[..., Plant] = Plant, compiled: bool = True) -> RunResult:
    """Run ``scenario`` with ``controller`` in process; deterministic for a seed. The loop is
    compiled (:mod:`~pneumatic_arc.experiment.closed_loop`) unless ``compiled`` is false or the plant
    is not :class:`Plant`; both loops give the same table bit for bit. A run that would not fit in
    the memory free now is refused before it starts (:class:`footprint.FootprintError`)."""
    footprint.check(scenario, footprint.runner_need('the in-process run'))
    cfg = config if config is not None else config_file.load(config_file.session_file(controller))
    amap = area_map if area_map is not None else AreaMap.load(config_file.DEFAULT_AREA_MAP)
    flow = model if model is not None else config_file.flow_model()
    seed = scenario.seed if seed is None else seed
    params = controller_params(controller, scenario, cfg, overrides)
    period = scenario.period_s
    reference = scenario.reference()
    p_d0, _ = reference.sample(0.0)
    plant = plant_factory(scenario.plant, seed=seed, initial_pressure_b_pa=p_d0)
    chamber = ChamberModel.from_plant(scenario.plant)
    motion = make_motion(scenario, chamber, amap, flow)
    first = plant.measure()
    kal_b = PressureKalman(period, cfg.kalman, first.pressure_b_pa)
    kal_s = PressureKalman(period, cfg.kalman, first.supply_pressure_pa)
    arc = ArcController(params, chamber, amap, flow, period) if isinstance(
        params, ArcParams) else None
    pid = PidController(params, period) if isinstance(params, PidParams) else None
    rate = ChamberRate(chamber, amap, flow) if cfg.kalman.model_input else None
    n = scenario.steps
    table = closed_loop.empty_table(n)
    compiled = compiled and plant_factory is Plant
    if compiled:  # no period: loads the compiled loop from numba's cache (start-up, like the files)
        closed_loop.run_periods(_loop_state(dataclasses.replace(scenario, duration_s=scenario.period_s),
                                            plant, first, kal_b, kal_s, rate, arc, pid, reference, motion), table,
                                0, 0,
                                period)
    started = time.perf_counter()
    if compiled:
        loop = _loop_state(scenario, plant, first, kal_b, kal_s, rate, arc, pid, reference, motion)
        chunk = max(1, n // 20) if progress is not None else n
        for start in range(0, n, chunk):
            closed_loop.run_periods(loop, table, start, min(n, start + chunk), period)
            if progress is not None:
                progress(min(n, start + chunk) / n)
    else:
        _interpreted_loop(table, scenario, plant, first, kal_b, kal_s, rate, arc, pid, reference, motion, progress)
    wall = time.perf_counter() - started
    out = {name: np.ascontiguousarray(table[:, i]) for i, name in enumerate(COLUMNS)}
    return RunResult(scenario, controller, seed, out, wall, params={'controller': params, 'kalman': cfg.kalman})


def _loop_state(scenario: Scenario, plant: Plant, first: PlantMeasurement, kal_b: PressureKalman,
                kal_s: PressureKalman, rate: ChamberRate | None, arc: ArcController | None,
                pid: PidController | None, reference: Reference,
                motion: Motion) -> closed_loop.LoopState:
    """The compiled loop's arrays: the objects' own state, and what depends on time alone worked
    out by the same objects the interpreted loop asks period by period."""
    n, period, p = scenario.steps, scenario.period_s, plant.params
    # the plant's generator after the first sample, in the order its samples would draw them
    noise = plant.noise.take_array(5 * (n - 1))
    first_sample = np.array([first.pressure_a_pa, first.pressure_b_pa, first.supply_pressure_pa, first.position_m,
                             first.velocity_m_per_s])
    steps = plant.steps_for(period)
    if arc is not None:
        rls = arc.rls
        ctrl = (True, arc.constants, arc.state, rls.beta, rls.gamma, rls.lower, rls.upper, arc.area_map.grid, True)
    else:
        assert pid is not None
        empty = np.zeros(1)
        ctrl = (False, pid.constants, pid.state, empty, np.zeros((1, 1)), empty, empty, np.zeros((3, 2)),
                pid.params.use_estimate)
    ref_times, ref_pressures = tables(reference)
    return closed_loop.LoopState(
        plant.state, plant.held, plant.packed, plant.segments, p.valve_hysteresis_enabled, p.valve_hysteresis_v,
        period / steps, steps, p.integrator == 'exponential', plant.sensors, first_sample, noise, kal_b.state,
        kal_s.state, kal_b.constants, kal_s.constants, rate is not None,
        rate.constants if rate is not None else np.zeros(1), rate.grid if rate is not None else np.zeros((3, 2)),
        np.full(3, np.nan), kind_of(reference), reference.constants(), ref_times,
        ref_pressures, arc.params.lead_step(0, period, 10**9) if arc is not None else 0,
        motion_plan(motion, np.arange(n) * period), *ctrl, n)


def _interpreted_loop(table: np.ndarray, scenario: Scenario, plant: Plant, first: PlantMeasurement,
                      kal_b: PressureKalman, kal_s: PressureKalman, rate: ChamberRate | None,
                      arc: ArcController | None, pid: PidController | None, reference: Reference, motion: Motion,
                      progress: Callable[[float], None] | None) -> None:
    """The loop in Python, period by period: for a plant other than :class:`Plant` (the bench's
    solve_ivp plant) and as the compiled loop's reference (``compiled=False``)."""
    n, period = scenario.steps, scenario.period_s
    meas = first
    report_every = max(1, n // 20)
    last = (np.nan, np.nan, np.nan)  # valve B's voltage, x and x' measured at the last period
    for k in range(n):
        t = k * period
        if k:
            meas = plant.measure()
        truth = plant.truth()
        # the model's rate over the period that just ended, from the estimates at its start
        f = rate(last[0], kal_b.pressure_pa, kal_s.pressure_pa, last[1], last[2]) if rate is not None and k else 0.0
        p_b, dp_b = kal_b.update(meas.pressure_b_pa, f)
        p_s, _ = kal_s.update(meas.supply_pressure_pa)
        p_d, dp_d = reference.sample(t)
        u_a = motion.command(t, meas.pressure_a_pa, meas.pressure_b_pa, p_s, meas.position_m)
        x_d = motion.desired_position(t)
        row = [t, meas.pressure_b_pa, truth.pressure_b_pa, p_b, dp_b, p_d, dp_d, meas.pressure_a_pa,
               truth.pressure_a_pa, meas.supply_pressure_pa, truth.supply_pressure_pa, p_s, truth.position_m,
               meas.position_m, truth.velocity_m_per_s, meas.velocity_m_per_s, np.nan if x_d is None else x_d, u_a]
        if arc is not None:
            lead = arc.params.lead_step(k, period, n - 1)
            dp_ff = dp_d if lead == k else reference.sample(lead * period)[1]
            a = arc.step(p_b, p_s, meas.position_m, meas.velocity_m_per_s, p_d, dp_ff)
            u_b = a.voltage_v
            row += [u_b, float(a.saturated), truth.temperature_b_k, kal_b.innovation_pa, a.q_md_kg_per_s,
                    a.q_mda_kg_per_s, a.q_mds1_kg_per_s, a.q_mds2_kg_per_s, a.d_p0_hat_pa_per_s,
                    *a.cq_charging, *a.cq_discharging]
        else:
            assert pid is not None
            pid_input = p_b if pid.params.use_estimate else meas.pressure_b_pa
            o = pid.step(pid_input, p_d)
            u_b = o.voltage_v
            row += [u_b, float(o.saturated), truth.temperature_b_k, kal_b.innovation_pa] + [np.nan] * 11 + [
                o.p_term_v, o.i_term_v, o.d_term_v]
        table[k, :len(row)] = row
        last = (u_b, meas.position_m, meas.velocity_m_per_s)
        plant.step(u_a, u_b, period)
        if progress is not None and (k + 1) % report_every == 0:
            progress((k + 1) / n)

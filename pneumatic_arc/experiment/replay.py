"""Re-run the estimators and the controller of a recorded session on its recorded inputs.

The Kalman filter runs again on the recorded raw pressures (driven by the model, where its
parameters say so, with the valve B voltages the samples say the rig applied), and the controller (ARC with its
d_p0 and C_q estimators, or the PID) on the re-estimated pressures, the recorded cylinder state
and the recorded reference, open loop: the plant does not answer the replayed commands. Where
valve A ran in closed loop (``motion_arc``, ``motion_pid``), chamber A's filter and the carriage's
run again on the recorded chamber A pressure, position and velocity, and valve A's controller on
their estimates and the scenario's motion reference (what the trajectory node previewed). With the
bag's own parameters the replay reproduces the recorded estimates and commands exactly; with
other parameters it shows what they would have estimated on the same data.

Parameters set while the session ran (``ros2 param set``, in the bag's ``/parameter_events``) are
applied at their times: a change the Kalman node, valve B's controller or valve A's closed-loop
controller took in period k is applied before the replay's step k, as the node did
(:mod:`pneumatic_arc.experiment.live_changes`); a change of the Kalman node reaches every filter
it runs (chamber B's, the supply's, chamber A's, the carriage's). What the replay does not rerun
(the bridge, the trajectory node, valve A's open loop), a parameter the node does not hold in its
dataclass, and a parameter ``--set`` holds for the whole replay are not applied; the result says
which changes were applied and why the others were not.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from plant_sim.param_spec import ParameterError, with_overrides
from pneumatic_arc.bag.reader import Recording
from pneumatic_arc.control import period_inputs as pi
from pneumatic_arc.control import registry, thermal_identification
from pneumatic_arc.control.arc import ArcController, ArcParams
from pneumatic_arc.control.area_map import AreaMap, AreaMapError
from pneumatic_arc.control.chamber_model import ChamberModel
from pneumatic_arc.control.pid import PidController, PidParams
from pneumatic_arc.estimation.carriage_kalman import CarriageKalman
from pneumatic_arc.estimation.chamber_rate import ChamberRate
from pneumatic_arc.estimation.kalman import KalmanParams, PressureKalman
from pneumatic_arc.experiment import config as config_file
from pneumatic_arc.experiment import scenario as scenario_file
from pneumatic_arc.experiment.live_changes import LiveChange, live_changes
from pneumatic_arc.experiment.motion import make_motion
from pneumatic_arc.experiment.runner import check_override_names

COMPARED = ('p_b_estimate_pa', 'dp_b_estimate_pa_per_s', 'p_s_estimate_pa', 'u_b_v', 'd_p0_hat_pa_per_s',
            'cq_in_a0', 'cq_out_a0', 'pid_i_v')
COMPARED_A = ('p_a_estimate_pa', 'x_estimate_m', 'v_estimate_m_per_s', 'u_a_v', 'x_error_m')
"""What a replay of valve A's closed loop adds (bags whose valve A tracked a position reference)."""


class ReplayError(ValueError):
    """The bag lacks what a replay needs, or an override is not a parameter."""


@dataclass
class ReplayResult:
    """Replayed columns, and the largest difference to the recorded ones."""

    data: dict[str, np.ndarray]
    max_abs_difference: dict[str, float]
    controller: str
    applied: list[LiveChange] = field(default_factory=list)
    """The session's live changes the replay applied at their times."""
    not_applied: list[tuple[LiveChange, str]] = field(default_factory=list)
    """The others, each with why."""


@dataclass
class _Schedule:
    """The live changes to apply, by step, per replayed node ('kalman', 'controller' or 'motion')."""

    steps: dict[int, list[tuple[str, LiveChange]]] = field(default_factory=dict)
    applied: list[LiveChange] = field(default_factory=list)
    not_applied: list[tuple[LiveChange, str]] = field(default_factory=list)

    def due(self, k: int) -> dict[str, dict[str, Any]]:
        """{'kalman' | 'controller' | 'motion': {name: value}} of the changes in effect from step ``k``."""
        out: dict[str, dict[str, Any]] = {}
        for target, change in self.steps.pop(k, []):
            out.setdefault(target, {})[change.name] = change.new
        return out


def _schedule(rec: Recording, controller: str, motion: str | None, held: dict[str, set[str]],
              period_s: float) -> _Schedule:
    """Sort the bag's live changes into the ones to apply (by step) and the others (with why); ``motion``
    is valve A's controller where the replay reruns it (closed loop), else None; ``held``: the names
    the overrides hold, by target ('kalman', 'controller', 'motion')."""
    spec = registry.spec(controller)
    fields_of = {config_file.ESTIMATOR: {f.name for f in dataclasses.fields(KalmanParams)},
                 spec.node: {f.name for f in dataclasses.fields(spec.params)}}
    targets = {config_file.ESTIMATOR: 'kalman', spec.node: 'controller'}
    if motion is not None:
        spec_a = registry.spec(motion)
        fields_of[spec_a.node] = {f.name for f in dataclasses.fields(spec_a.params)}
        targets[spec_a.node] = 'motion'
    schedule = _Schedule()
    for change in live_changes(rec.custom_data, rec.parameter_updates):
        node = change.node_name
        if node not in fields_of:
            schedule.not_applied.append((change, f'the replay does not rerun {node}'))
        elif change.name not in fields_of[node] or change.new is None:
            schedule.not_applied.append((change, f'{change.name} is not a parameter {node} computes with'))
        elif change.name in held.get(targets[node], set()):
            option = '--set-motion' if targets[node] == 'motion' else '--set'
            schedule.not_applied.append((change, f'{option} holds {change.name} for the whole replay'))
        else:
            k = max(0, round(change.time_s / period_s))
            schedule.steps.setdefault(k, []).append((targets[node], change))
            schedule.applied.append(change)
    return schedule


def _split_overrides(overrides: dict[str, Any], controller: str,
                     motion: str) -> tuple[dict[str, Any], dict[str, Any]]:
    """``--set`` as (the Kalman filter's, valve B's controller's) values; a name of neither is refused
    (:func:`runner.check_override_names`, which points a name of valve A's controller to --set-motion)."""
    kalman_names = {f.name for f in dataclasses.fields(KalmanParams)}
    own_names = {f.name for f in dataclasses.fields(registry.spec(controller).params)}
    try:
        check_override_names(list(overrides), 'b', controller, motion, tuple(kalman_names), config_file.ESTIMATOR)
    except ParameterError as exc:
        raise ReplayError(str(exc)) from None
    return ({k: v for k, v in overrides.items() if k in kalman_names},
            {k: v for k, v in overrides.items() if k in own_names})


def _motion_overrides(overrides: dict[str, Any], rec: Recording, controller: str, motion: str,
                      closed: bool) -> dict[str, Any]:
    """``--set-motion``: values of valve A's controller, which the replay reruns where it ran in closed loop."""
    if overrides and not closed:
        msg = (f'--set-motion {", ".join(overrides)}: {rec.path} ran valve A with {motion}, which the replay does '
               'not rerun (it reruns a closed-loop controller of valve A).')
        raise ReplayError(msg)
    try:
        check_override_names(list(overrides), 'a', motion, controller)
    except ParameterError as exc:
        raise ReplayError(str(exc)) from None
    return overrides


def _changed(params: Any, values: dict[str, Any], node: str, time_s: float) -> Any:
    try:
        return with_overrides(params, values, f'the change at {time_s:.3f} s to {node}')
    except ParameterError as exc:
        raise ReplayError(str(exc)) from None


class _Chain:
    """The Kalman filters and the controller as the session ran them, stepped on the recorded inputs."""

    def __init__(self, rec: Recording, sc: Any, kalman: KalmanParams, own: ArcParams | PidParams,
                 area_map: AreaMap | None) -> None:
        custom, d = rec.custom_data, rec.data
        self.kalman = kalman
        self.kal_b = PressureKalman(sc.period_s, kalman, float(d['p_b_measured_pa'][0]))
        self.kal_s = PressureKalman(sc.period_s, kalman, float(d['p_s_measured_pa'][0]))
        # the bag's own valve map and flow model (bags before they were recorded: the shipped files)
        try:
            amap = area_map if area_map is not None else (
                AreaMap.parse(custom['area_map'], 'area map (custom data)') if 'area_map' in custom
                else AreaMap.load(config_file.DEFAULT_AREA_MAP))
            flow = (thermal_identification.parse(custom['flow_model'], 'flow model (custom data)')
                    if 'flow_model' in custom else config_file.flow_model())
        except (AreaMapError, ParameterError) as exc:
            raise ReplayError(f'{rec.path}: {exc}') from None
        self.amap, self.flow = amap, flow
        chamber = ChamberModel.from_plant(sc.plant)
        self.arc = ArcController(own, chamber, amap, flow, sc.period_s) if isinstance(own, ArcParams) else None
        self.pid = PidController(own, sc.period_s) if isinstance(own, PidParams) else None
        self.rate = ChamberRate(chamber, amap, flow) if kalman.model_input else None
        self.node = registry.spec('arc' if self.arc is not None else 'pid').node

    def apply(self, due: dict[str, dict[str, Any]], time_s: float) -> None:
        """The live changes in effect from this step on (set_params, as the nodes' callbacks do)."""
        if 'kalman' in due:
            self.kalman = _changed(self.kalman, due['kalman'], 'kalman_node', time_s)
            self.kal_b.set_params(self.kalman)
            self.kal_s.set_params(self.kalman)
        if 'controller' in due and self.arc is not None:
            self.arc.set_params(_changed(self.arc.params, due['controller'], self.node, time_s))
        elif 'controller' in due and self.pid is not None:
            self.pid.set_params(_changed(self.pid.params, due['controller'], self.node, time_s))

    def step(self, k: int, d: dict[str, np.ndarray], applied_v: float, lead_end: int,
             out: dict[str, np.ndarray]) -> None:
        """Step ``k``: the filters on the recorded pressures, the controller on their estimates."""
        n = len(d['time_s'])
        f = self.rate(applied_v, self.kal_b.pressure_pa, self.kal_s.pressure_pa, float(d['x_measured_m'][k - 1]),
                      float(d['v_measured_m_per_s'][k - 1])) if self.rate is not None and k else 0.0
        p_b, dp_b = self.kal_b.update(float(d['p_b_measured_pa'][k]), f)
        p_s, _ = self.kal_s.update(float(d['p_s_measured_pa'][k]))
        out['p_b_estimate_pa'][k], out['dp_b_estimate_pa_per_s'][k], out['p_s_estimate_pa'][k] = p_b, dp_b, p_s
        p_d = float(d['p_b_desired_pa'][k])
        if self.arc is not None:
            # the feed-forward lead reads the recorded reference ahead (the bag's end at most)
            period_s = self.arc.period_s
            dp_ff = float(d['dp_b_desired_pa_per_s'][min(self.arc.params.lead_step(k, period_s, lead_end), n - 1)])
            o = self.arc.step(p_b, p_s, float(d['x_measured_m'][k]), float(d['v_measured_m_per_s'][k]), p_d, dp_ff)
            out['u_b_v'][k], out['d_p0_hat_pa_per_s'][k] = o.voltage_v, o.d_p0_hat_pa_per_s
            out['cq_in_a0'][k], out['cq_out_a0'][k] = o.cq_charging[0], o.cq_discharging[0]
        elif self.pid is not None:
            po = self.pid.step(p_b if self.pid.params.use_estimate else float(d['p_b_measured_pa'][k]), p_d)
            out['u_b_v'][k], out['pid_i_v'][k] = po.voltage_v, po.i_term_v


def replay(rec: Recording, overrides: dict[str, Any] | None = None, area_map: AreaMap | None = None,
           motion_overrides: dict[str, Any] | None = None) -> ReplayResult:
    """Replay ``rec`` with its recorded parameters changed by ``overrides`` (the Kalman filter's and
    valve B's controller's) and ``motion_overrides`` (valve A's closed-loop controller's; see module
    docstring)."""
    custom = rec.custom_data
    controller = custom.get('controller', '')
    if controller not in registry.names('b') or 'scenario' not in custom or 'parameters_0' not in custom:
        msg = f'{rec.path}: the bag does not say which controller, scenario and parameters it ran; cannot replay.'
        raise ReplayError(msg)
    sc = scenario_file.parse_text(custom['scenario'], rec.path / 'scenario (custom data)')
    cfg = config_file.from_sections(_bag_sections(custom), 'bag parameters')
    motion = custom.get('motion_controller', registry.OPEN_LOOP)
    closed = motion in registry.REGISTRY and registry.spec(motion).closed_loop_motion
    kalman_over, own_over = _split_overrides(overrides or {}, controller, motion)
    motion_over = _motion_overrides(motion_overrides or {}, rec, controller, motion, closed)
    try:
        kalman = with_overrides(cfg.kalman, kalman_over, '--set')
        own = with_overrides(cfg.controller(controller), own_over, '--set')
        own_a = with_overrides(cfg.controller(motion), motion_over, '--set-motion') if closed else None
    except ParameterError as exc:
        raise ReplayError(str(exc)) from None
    held = {'kalman': set(kalman_over), 'controller': set(own_over), 'motion': set(motion_over)}
    schedule = _schedule(rec, controller, motion if closed else None, held, sc.period_s)
    # a change before the first sample: the filters and the controllers start with it, as the nodes' do
    first = schedule.due(0)
    kalman = _changed(kalman, first['kalman'], 'kalman_node', 0.0) if 'kalman' in first else kalman
    own = _changed(own, first['controller'], registry.spec(controller).node, 0.0) if 'controller' in first else own
    if 'motion' in first:
        own_a = _changed(own_a, first['motion'], registry.spec(motion).node, 0.0)
    chain = _Chain(rec, sc, kalman, own, area_map)
    d = rec.data
    n = len(d['time_s'])
    out = {name: np.full(n, np.nan) for name in COMPARED}
    # the voltage applied over the period that ended at each sample; where the samples do not say (bags
    # before 0.5, an in-process run's table), the command answering the sample before
    applied = np.asarray(d.get('u_b_applied_v', np.full(n, np.nan)), dtype=float).copy()
    unknown = ~np.isfinite(applied)
    applied[1:][unknown[1:]] = np.asarray(d['u_b_v'], dtype=float)[:-1][unknown[1:]]
    valve_a = _ValveA(rec, sc, kalman, own_a, motion, chain.amap, chain.flow, out) if closed else None
    for k in range(n):
        if k in schedule.steps:
            due = schedule.due(k)
            chain.apply(due, k * sc.period_s)
            if valve_a is not None:
                valve_a.apply(due, chain.kalman, k * sc.period_s)
        if valve_a is not None:  # chamber A's filter predicts from the estimates at the period's start
            valve_a.predict_rate(k, d, chain.kal_s.pressure_pa)
        chain.step(k, d, float(applied[k]), sc.steps - 1, out)
        if valve_a is not None:
            valve_a.step(k, d, out)
    return ReplayResult(out, _differences(out, d), controller, schedule.applied, schedule.not_applied)


class _ValveA:
    """Chamber A's filter, the carriage's and valve A's closed-loop controller, stepped as the nodes step them."""

    def __init__(self, rec: Recording, sc: Any, kalman: KalmanParams, own: Any, motion: str, amap: AreaMap,
                 flow: Any, out: dict[str, np.ndarray]) -> None:
        d = rec.data
        n = len(d['time_s'])
        self.kal_a = PressureKalman(sc.period_s, kalman.chamber_a(), float(d['p_a_measured_pa'][0]))
        self.carriage = CarriageKalman(sc.period_s, kalman.position_noise_m, kalman.velocity_noise_m_per_s,
                                       kalman.jerk_noise_m_per_s3, float(d['x_measured_m'][0]),
                                       float(d['v_measured_m_per_s'][0]))
        chamber = ChamberModel.from_plant(sc.plant)
        self.chamber_a_model_input = kalman.chamber_a_model_input
        # kalman_node has the model where either filter starts driven by it, and drives chamber A's while
        # chamber_a_model_input says so
        self.rate = ChamberRate(chamber, amap, flow) if kalman.model_input or kalman.chamber_a_model_input else None
        reference = make_motion(sc)
        self.node = registry.spec(motion).node
        self.law = registry.spec(motion).build(own, registry.ControlContext(chamber, amap, flow, sc.period_s,
                                                                           reference.limits_m))
        self.desired = reference.desired_motion(0, n, sc.period_s)
        applied = np.asarray(d.get('u_a_applied_v', np.full(n, np.nan)), dtype=float).copy()
        unknown = ~np.isfinite(applied)
        applied[1:][unknown[1:]] = np.asarray(d['u_a_v'], dtype=float)[:-1][unknown[1:]]
        self.applied = applied
        self.model_rate = 0.0
        self.inputs = pi.empty()
        for name in COMPARED_A:
            out[name] = np.full(n, np.nan)

    def apply(self, due: dict[str, dict[str, Any]], kalman: KalmanParams, time_s: float) -> None:
        """The live changes in effect from this step on: the Kalman node's ``kalman`` (after the change) to
        chamber A's filter and the carriage's, as kalman_node sets them, and valve A's controller's own."""
        if 'kalman' in due:
            self.kal_a.set_params(kalman.chamber_a())
            self.carriage.set_noise(kalman.position_noise_m, kalman.velocity_noise_m_per_s, kalman.jerk_noise_m_per_s3)
            self.chamber_a_model_input = kalman.chamber_a_model_input
        if 'motion' in due:
            self.law.set_params(_changed(self.law.params, due['motion'], self.node, time_s))

    def predict_rate(self, k: int, d: dict[str, np.ndarray], supply_pa: float) -> None:
        """The model's rate of chamber A over the period that ended at sample ``k`` (with chamber_a_model_input)."""
        self.model_rate = 0.0
        if self.rate is not None and self.chamber_a_model_input and k:
            previous = (float(d['x_measured_m'][k - 1]), float(d['v_measured_m_per_s'][k - 1]))
            self.model_rate = self.rate.chamber_a(float(self.applied[k]), self.kal_a.pressure_pa, supply_pa, *previous)

    def step(self, k: int, d: dict[str, np.ndarray], out: dict[str, np.ndarray]) -> None:
        """Step ``k``: the two filters on the recorded readings, the law on the estimates (as estimates_into)."""
        p_a, dp_a = self.kal_a.update(float(d['p_a_measured_pa'][k]), self.model_rate)
        x, v, a = self.carriage.update(float(d['x_measured_m'][k]), float(d['v_measured_m_per_s'][k]))
        inp = self.inputs
        inp[pi.P_A_M], inp[pi.P_B_M] = d['p_a_measured_pa'][k], d['p_b_measured_pa'][k]
        inp[pi.X_M], inp[pi.V_M] = d['x_measured_m'][k], d['v_measured_m_per_s'][k]
        inp[pi.P_B], inp[pi.DP_B] = out['p_b_estimate_pa'][k], out['dp_b_estimate_pa_per_s'][k]
        inp[pi.P_S] = out['p_s_estimate_pa'][k]
        inp[pi.P_A], inp[pi.DP_A], inp[pi.X], inp[pi.V], inp[pi.A] = p_a, dp_a, x, v, a
        inp[pi.X_D:pi.MOTION_ACTIVE + 1] = (self.desired[0][k], self.desired[1][k], self.desired[2][k],
                                            self.desired[3][k], math.nan, 1.0)
        o = self.law.step(inp)
        out['p_a_estimate_pa'][k], out['x_estimate_m'][k], out['v_estimate_m_per_s'][k] = p_a, x, v
        out['u_a_v'][k], out['x_error_m'][k] = float(o[0]), float(o[2])


def _bag_sections(custom: dict[str, str]) -> dict[str, dict[str, Any]]:
    """The session's parameter files as one (``parameters_0``, ``parameters_1``, ...: a later file's keys win, as
    the nodes read them): valve B's file, then valve A's."""
    merged: dict[str, dict[str, Any]] = {}
    i = 0
    while f'parameters_{i}' in custom:
        for node, values in config_file.parse_sections(custom[f'parameters_{i}'], 'bag parameters').items():
            merged.setdefault(node, {}).update(values)
        i += 1
    return merged


def _differences(out: dict[str, np.ndarray], recorded_data: dict[str, np.ndarray]) -> dict[str, float]:
    """The largest |replayed - recorded| of each column both have."""
    diff = {}
    for name, values in out.items():
        recorded = recorded_data.get(name)
        if recorded is None or not np.any(np.isfinite(values)):
            continue
        both = np.isfinite(values) & np.isfinite(recorded)
        diff[name] = float(np.max(np.abs(values[both] - recorded[both]))) if np.any(both) else float('nan')
    return diff

"""Re-run the estimators and the controller of a recorded session on its recorded inputs.

The Kalman filter runs again on the recorded raw pressures (driven by the model, where its
parameters say so, with the valve B voltages the samples say the rig applied), and the controller (ARC with its
d_p0 and C_q estimators, or the PID) on the re-estimated pressures, the recorded cylinder state
and the recorded reference, open loop: the plant does not answer the replayed commands. With the
bag's own parameters the replay reproduces the recorded estimates and commands exactly; with
other parameters it shows what they would have estimated on the same data.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from plant_sim.param_spec import ParameterError, with_overrides
from pneumatic_arc.bag.reader import Recording
from pneumatic_arc.control import thermal_identification
from pneumatic_arc.control.arc import ArcController, ArcParams
from pneumatic_arc.control.area_map import AreaMap, AreaMapError
from pneumatic_arc.control.chamber_model import ChamberModel
from pneumatic_arc.control.pid import PidController, PidParams
from pneumatic_arc.estimation.chamber_rate import ChamberRate
from pneumatic_arc.estimation.kalman import KalmanParams, PressureKalman
from pneumatic_arc.experiment import config as config_file
from pneumatic_arc.experiment import scenario as scenario_file

COMPARED = ('p_b_estimate_pa', 'dp_b_estimate_pa_per_s', 'p_s_estimate_pa', 'u_b_v', 'd_p0_hat_pa_per_s',
            'cq_in_a0', 'cq_out_a0', 'pid_i_v')


class ReplayError(ValueError):
    """The bag lacks what a replay needs, or an override is not a parameter."""


@dataclass
class ReplayResult:
    """Replayed columns, and the largest difference to the recorded ones."""

    data: dict[str, np.ndarray]
    max_abs_difference: dict[str, float]
    controller: str


def _split_overrides(overrides: dict[str, Any], controller: str) -> tuple[dict[str, Any], dict[str, Any]]:
    kalman_names = {f.name for f in dataclasses.fields(KalmanParams)}
    own_cls = config_file.NODE_SECTIONS['arc_node' if controller == 'arc' else 'pid_node']
    own_names = {f.name for f in dataclasses.fields(own_cls)}
    unknown = [k for k in overrides if k not in kalman_names | own_names]
    if unknown:
        msg = (f'--set {", ".join(unknown)}: not a parameter of kalman_node or {controller}_node '
               f'(known: {", ".join(sorted(kalman_names | own_names))}).')
        raise ReplayError(msg)
    return ({k: v for k, v in overrides.items() if k in kalman_names},
            {k: v for k, v in overrides.items() if k in own_names})


def replay(rec: Recording, overrides: dict[str, Any] | None = None, area_map: AreaMap | None = None) -> ReplayResult:
    """Replay ``rec`` with its recorded parameters changed by ``overrides`` (see module docstring)."""
    custom = rec.custom_data
    controller = custom.get('controller', '')
    if controller not in ('arc', 'pid') or 'scenario' not in custom or 'parameters_0' not in custom:
        msg = f'{rec.path}: the bag does not say which controller, scenario and parameters it ran; cannot replay.'
        raise ReplayError(msg)
    sc = scenario_file.parse_text(custom['scenario'], rec.path / 'scenario (custom data)')
    cfg = config_file.from_sections(config_file.parse_sections(custom['parameters_0'], 'bag parameters'),
                                    'bag parameters')
    kalman_over, own_over = _split_overrides(overrides or {}, controller)
    try:
        kalman = with_overrides(cfg.kalman, kalman_over, '--set')
        own = with_overrides(cfg.arc if controller == 'arc' else cfg.pid, own_over, '--set')
    except ParameterError as exc:
        raise ReplayError(str(exc)) from None
    d = rec.data
    n = len(d['time_s'])
    out = {name: np.full(n, np.nan) for name in COMPARED}
    kal_b = PressureKalman(sc.period_s, kalman, float(d['p_b_measured_pa'][0]))
    kal_s = PressureKalman(sc.period_s, kalman, float(d['p_s_measured_pa'][0]))
    # the bag's own valve map and flow model (bags before they were recorded: the shipped files)
    try:
        amap = area_map if area_map is not None else (
            AreaMap.parse(custom['area_map'], 'area map (custom data)') if 'area_map' in custom
            else AreaMap.load(config_file.DEFAULT_AREA_MAP))
        flow = (thermal_identification.parse(custom['flow_model'], 'flow model (custom data)')
                if 'flow_model' in custom else config_file.flow_model())
    except (AreaMapError, ParameterError) as exc:
        raise ReplayError(f'{rec.path}: {exc}') from None
    chamber = ChamberModel.from_plant(sc.plant)
    arc = ArcController(own, chamber, amap, flow, sc.period_s) if isinstance(own, ArcParams) else None
    pid = PidController(own, sc.period_s) if isinstance(own, PidParams) else None
    rate = ChamberRate(chamber, amap, flow) if kalman.model_input else None
    # the voltage applied over the period that ended at each sample; where the samples do not say (bags
    # before 0.5, an in-process run's table), the command answering the sample before
    applied = np.asarray(d.get('u_b_applied_v', np.full(n, np.nan)), dtype=float).copy()
    unknown = ~np.isfinite(applied)
    applied[1:][unknown[1:]] = np.asarray(d['u_b_v'], dtype=float)[:-1][unknown[1:]]
    for k in range(n):
        f = rate(float(applied[k]), kal_b.pressure_pa, kal_s.pressure_pa, float(d['x_measured_m'][k - 1]),
                 float(d['v_measured_m_per_s'][k - 1])) if rate is not None and k else 0.0
        p_b, dp_b = kal_b.update(float(d['p_b_measured_pa'][k]), f)
        p_s, _ = kal_s.update(float(d['p_s_measured_pa'][k]))
        out['p_b_estimate_pa'][k], out['dp_b_estimate_pa_per_s'][k], out['p_s_estimate_pa'][k] = p_b, dp_b, p_s
        p_d = float(d['p_b_desired_pa'][k])
        if arc is not None:
            # the feed-forward lead reads the recorded reference ahead (the bag's end at most)
            dp_ff = float(d['dp_b_desired_pa_per_s'][min(arc.params.lead_step(k, sc.period_s, sc.steps - 1), n - 1)])
            o = arc.step(p_b, p_s, float(d['x_measured_m'][k]), float(d['v_measured_m_per_s'][k]), p_d, dp_ff)
            out['u_b_v'][k], out['d_p0_hat_pa_per_s'][k] = o.voltage_v, o.d_p0_hat_pa_per_s
            out['cq_in_a0'][k], out['cq_out_a0'][k] = o.cq_charging[0], o.cq_discharging[0]
        elif pid is not None:
            po = pid.step(p_b if pid.params.use_estimate else float(d['p_b_measured_pa'][k]), p_d)
            out['u_b_v'][k], out['pid_i_v'][k] = po.voltage_v, po.i_term_v
    diff = {}
    for name, values in out.items():
        recorded = d.get(name)
        if recorded is None or not np.any(np.isfinite(values)):
            continue
        both = np.isfinite(values) & np.isfinite(recorded)
        diff[name] = float(np.max(np.abs(values[both] - recorded[both]))) if np.any(both) else float('nan')
    return ReplayResult(out, diff, controller)

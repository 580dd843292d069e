"""Adaptive robust pressure controller of chamber B (seed Section 2, Eq. 5-22, Fig. 3).

Step 1, Eq. (8)-(12), with V_b = V_b0 + A_b (L - x) and e_p = p_b - p_bd:

.. math::

    q_{md} &= q_{mda} + q_{mds1} + q_{mds2}\\\\
    q_{mda} &= -\\alpha\\frac{p_b A_b}{R T_s}\\dot x - \\frac{V_b}{R T_s}\\hat d_{p0}
              + \\frac{V_b}{R T_s}\\dot p_{bd}\\\\
    q_{mds1} &= -k_p e_p \\frac{V_b}{R T_s}, \\qquad
    q_{mds2} = -k_{s1}\\,\\mathrm{sat}(e_p/\\eta)\\frac{V_b}{R T_s}

(the seed's Eq. 12 lost the function name; a boundary-layer saturation satisfies Eq. 14), and
Eq. (16)-(18): d/dt d_p0_hat = Proj(Gamma_1 e_p). The robust gain of Eq. (12) grows with the size
of the model compensation, as Yao's ARC needs it to dominate a flow error that grows with the
flow: k_s1 becomes h = k_s1 + delta/(1-delta) |q_mda| R T_s / V_b for a relative flow error
bounded by delta (``flow_error_bound``; 0 is the seed's constant k_s1). Derivation and the bound
it gives in docs/equations.md. ``feedforward_lead_s`` lets the caller hand q_mda the reference's
dp_bd/dt that far ahead (:meth:`ArcParams.lead_step`), to lead the valve's spool.

Step 2, Eq. (19)-(22): C_q = a0 + a1 p_r + a2 p_r^2 of each flow path by projected least
squares. Both sides of Eq. (5) pass the stable filter H(s) = 1/(tau s + 1), so dp_b/dt is never
differentiated numerically: H[s p_b] = (p_b - H[p_b]) / tau. The regression carries its own
constant offset as a seventh parameter (bounded like d_p0_hat) instead of subtracting the
direct estimate d_p0_hat: with d_p0_hat on the known side, the gradient law of Eq. (16) and the
least squares explain the same residual and C_q drifts away from the truth (seen: 0.96 where
the valve was 25 % larger). The control law uses d_p0_hat of Eq. (16) only.

Step 3: solve q_m(u) = alpha_in q_in(u) - alpha_out q_out(u) = q_md for u with the estimated C_q
and the fitted A_e(u) map; clamp to 0..10 V and report saturation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from plant_sim.param_spec import ParameterError, param, validate
from pneumatic_arc.control.area_map import AreaMap
from pneumatic_arc.control.chamber_model import ChamberModel
from pneumatic_arc.control.flow_model import FlowModelParams, flow_coefficient, path_gain
from pneumatic_arc.control.rls import ProjectedLeastSquares

PLAUSIBLE_PRESSURE_PA = 1e8
"""Inputs above this (1000 bar) are treated as sensor faults: the valve goes to its safe state."""
REGRESSION_SCALE_PA_PER_S = 1e6
"""Both sides of Eq. (19) are divided by this, so the least-squares gain is of order one."""


@dataclass(frozen=True)
class ArcParams:
    """Gains, bounds and adaptation settings of the ARC pressure controller."""

    k_p_per_s: float = param(40.0, unit='1/s', lo=0.0, hi=1e4, doc='linear robust feedback gain k_p, Eq. (11)')
    k_s1_pa_per_s: float = param(2.0e4, unit='Pa/s', lo=0.0, hi=1e8,
                                 doc='nonlinear robust feedback gain k_s1, Eq. (12)')
    eta_pa: float = param(2000.0, unit='Pa', lo=0.0, lo_open=True, hi=1e6, doc='boundary layer eta, Eq. (12)')
    gamma_d_per_s: float = param(200.0, unit='1/s^2', lo=0.0, hi=1e7,
                                 doc='adaptation rate Gamma_1 of d_p0_hat, Eq. (16)')
    flow_error_bound: float = param(0.0, unit='1', lo=0.0, hi=0.9,
                                    doc='bound delta on the relative error of the delivered flow: the robust gain '
                                        'grows by delta/(1-delta) |dp/dt of q_mda| (docs/equations.md)')
    feedforward_lead_s: float = param(0.0, unit='s', lo=0.0, hi=0.05,
                                      doc='q_mda takes dp_bd/dt this far ahead (rounded to periods): leads the '
                                          'lag of spool, sensor and filter (docs/equations.md)')
    d_p0_max_pa_per_s: float = param(3.0e5, unit='Pa/s', lo=0.0, hi=1e8,
                                     doc='projection bound |d_p0_hat| <= this, Eq. (16)')
    adapt_cq: bool = param(True, unit='', doc='estimate C_q on line (Step 2)')
    cq_initial: str = param('1.0 0.0 0.0', unit='1', doc='a0 a1 a2 of C_q at start, both paths, Eq. (4)')
    cq_lower: str = param('0.6 -0.5 -0.5', unit='1', doc='projection lower bounds of a0 a1 a2')
    cq_upper: str = param('1.4 0.5 0.5', unit='1', doc='projection upper bounds of a0 a1 a2')
    rls_initial_gain: float = param(10.0, unit='1', lo=0.0, lo_open=True, hi=1e6,
                                    doc='Gamma_2(0) = this * I (regression scaled by 1e6 Pa/s)')
    rls_forgetting_per_s: float = param(0.2, unit='1/s', lo=0.0, hi=100.0, doc='forgetting factor alpha_2, Eq. (22)')
    rls_normalisation: float = param(1.0, unit='1', lo=0.0, hi=1e6, doc='nu of Eq. (21)-(22)')
    rls_gain_limit: float = param(100.0, unit='1', lo=0.0, lo_open=True, hi=1e9,
                                  doc='no forgetting while trace(Gamma_2) exceeds this')
    rls_filter_time_constant_s: float = param(0.02, unit='s', lo=1e-4, hi=10.0,
                                              doc='tau of the regression filter 1/(tau s + 1)')

    def __post_init__(self) -> None:
        validate(self, 'ArcParams')
        lo, init, hi = (self.vector(n) for n in ('cq_lower', 'cq_initial', 'cq_upper'))
        if np.any(lo > init) or np.any(init > hi):
            msg = 'ArcParams: need cq_lower <= cq_initial <= cq_upper for each of a0 a1 a2.'
            raise ParameterError(msg)

    def lead_step(self, step: int, period_s: float, last_step: int) -> int:
        """The period whose dp_bd/dt the model compensation of period ``step`` takes: ``step`` plus
        the lead in whole periods, the reference's last period at most (the graph's preview and the
        in-process runner both ask this, so they stay equal bit for bit)."""
        return min(step + round(self.feedforward_lead_s / period_s), last_step)

    def vector(self, name: str) -> np.ndarray:
        """One of the three-number string fields (cq_initial, cq_lower, cq_upper) as an array."""
        text = getattr(self, name)
        try:
            values = np.array([float(v) for v in text.replace(',', ' ').split()])
        except ValueError:
            values = np.array([])
        if values.shape != (3,) or not np.all(np.isfinite(values)):
            msg = f'ArcParams: {name} must be three numbers "a0 a1 a2", not {text!r}.'
            raise ParameterError(msg)
        return values


@dataclass(frozen=True)
class ArcOutput:
    """Everything one ARC step computed (the arc/state message carries all of it)."""

    voltage_v: float
    saturated: bool
    error_pa: float
    q_md_kg_per_s: float
    q_mda_kg_per_s: float
    q_mds1_kg_per_s: float
    q_mds2_kg_per_s: float
    d_p0_hat_pa_per_s: float
    cq_charging: tuple[float, float, float]
    cq_discharging: tuple[float, float, float]
    effective_area_m2: float


def saturation(value: float) -> float:
    """sat(z) = z for |z| <= 1, sign(z) otherwise."""
    return max(-1.0, min(1.0, value))


class ArcController:
    """ARC for chamber B, one call per control period (see module docstring)."""

    def __init__(self, params: ArcParams, chamber: ChamberModel, area_map: AreaMap, model: FlowModelParams,
                 period_s: float) -> None:
        self.params = params
        self.chamber = chamber
        self.area_map = area_map
        self.model = model
        self.period_s = period_s
        self.d_p0_hat = 0.0
        init = params.vector('cq_initial')
        offset_bound = params.d_p0_max_pa_per_s / REGRESSION_SCALE_PA_PER_S
        self.rls = ProjectedLeastSquares(
            np.concatenate([init, init, [0.0]]),
            np.concatenate([params.vector('cq_lower')] * 2 + [[-offset_bound]]),
            np.concatenate([params.vector('cq_upper')] * 2 + [[offset_bound]]),
            initial_gain=params.rls_initial_gain, forgetting_per_s=params.rls_forgetting_per_s,
            normalisation=params.rls_normalisation, gain_limit=params.rls_gain_limit)
        # states of the regression filter H(s) = 1/(tau s + 1)
        self._p_f = math.nan  # set from the first pressure the controller sees
        self._known_f = 0.0
        self._phi_f = [0.0] * 7
        self._filter_weight = (math.nan, 0.0)  # (tau it was computed for, 1 - exp(-T/tau))
        self._last_voltage = 5.0
        self._fallback = 5.0

    def set_params(self, params: ArcParams) -> None:
        """Apply new gains from the next step on (estimates and filters are kept)."""
        self.params = params
        self.rls.forgetting_per_s = params.rls_forgetting_per_s
        self.rls.normalisation = params.rls_normalisation
        self.rls.gain_limit = params.rls_gain_limit

    def _regressor(self, voltage_v: float, gains: tuple[float, float, float, float], volume_m3: float) -> list[float]:
        """phi of Eq. (19): dp_b/dt's flow terms per coefficient [Pa/s], unscaled; ``gains`` are
        (g_in, p_r,in, g_out, p_r,out) of :func:`path_gain` at this period's pressures."""
        m, c = self.model, self.chamber
        g_in, pr_in, g_out, pr_out = gains
        a_in, a_out = self.area_map.areas(voltage_v)
        rt_v = m.gas_constant_j_per_kg_k * c.supply_temperature_k / volume_m3
        w_in = rt_v * m.alpha_in * a_in * g_in
        w_out = -rt_v * m.alpha_out * a_out * g_out
        # the last entry is the regression's own constant offset (in Pa/s), see the module docstring
        return [w_in, w_in * pr_in, w_in * pr_in**2, w_out, w_out * pr_out, w_out * pr_out**2,
                REGRESSION_SCALE_PA_PER_S]

    def step(self, pressure_pa: float, supply_pressure_pa: float, position_m: float, velocity_m_per_s: float,
             desired_pa: float, desired_rate_pa_per_s: float) -> ArcOutput:
        """One control period: Steps 1-3, then the adaptation laws for the next period.
        ``desired_rate_pa_per_s`` is dp_bd/dt at the lead's period (:meth:`ArcParams.lead_step`)."""
        prm, m, c = self.params, self.model, self.chamber
        inputs = (pressure_pa, supply_pressure_pa, position_m, velocity_m_per_s, desired_pa, desired_rate_pa_per_s)
        # one sum is non-finite when any input is (or when they overflow, which _plausible refuses too)
        if not math.isfinite(math.fsum(inputs)) or not self._plausible(*inputs):
            return self._safe_output()
        p_b, p_s, x, v = pressure_pa, supply_pressure_pa, position_m, velocity_m_per_s
        volume = c.volume_b_m3(x)
        rt = m.gas_constant_j_per_kg_k * c.supply_temperature_k
        vb_rt = volume / rt
        e_p = p_b - desired_pa
        # Eq. (9): q_mda = -a p_b A_b xdot/(R T_s) - V_b/(R T_s) d_p0_hat + V_b/(R T_s) dp_bd/dt
        q_mda = -m.alpha * p_b * c.piston_area_m2 * v / rt - vb_rt * self.d_p0_hat + vb_rt * desired_rate_pa_per_s
        # Eq. (11): q_mds1 = -k_p e_p V_b/(R T_s)
        q_mds1 = -prm.k_p_per_s * e_p * vb_rt
        # Eq. (12) with a gain that dominates a flow error of up to delta: q_mds2 = -h sat(e_p/eta) V_b/(R T_s),
        # h = k_s1 + delta/(1 - delta) |q_mda| R T_s / V_b
        delta = prm.flow_error_bound
        h = prm.k_s1_pa_per_s + delta / (1.0 - delta) * abs(q_mda) / vb_rt
        q_mds2 = -h * saturation(e_p / prm.eta_pa) * vb_rt
        q_md = q_mda + q_mds1 + q_mds2
        # Step 3: q_m(u) = a_in A_in(u) C_q,in C_m p_s/sqrt(T) - a_out A_out(u) C_q,out C_m p_b/sqrt(T) = q_md
        beta = self.rls.beta
        g_in, pr_in = path_gain(p_s, p_b, c.supply_temperature_k, m)
        g_out, pr_out = path_gain(p_b, c.ambient_pressure_pa, c.supply_temperature_k, m)
        c_in = m.alpha_in * flow_coefficient(pr_in, beta[:3]) * g_in
        c_out = m.alpha_out * flow_coefficient(pr_out, beta[3:]) * g_out
        voltage, saturated = self.area_map.invert(q_md, c_in, c_out)
        a_in, a_out = self.area_map.areas(voltage)
        effective_area = a_in if voltage >= 5.0 else a_out
        self._adapt(e_p, p_b, v, volume, (g_in, pr_in, g_out, pr_out))
        self._last_voltage = voltage
        return ArcOutput(voltage, saturated, e_p, q_md, q_mda, q_mds1, q_mds2, self.d_p0_hat,
                         (float(beta[0]), float(beta[1]), float(beta[2])),
                         (float(beta[3]), float(beta[4]), float(beta[5])), effective_area)

    def _adapt(self, e_p: float, p_b: float, v: float, volume: float, gains: tuple[float, float, float, float]) -> None:
        prm, t = self.params, self.period_s
        # Eq. (16)-(17): d_p0_hat <- Proj(d_p0_hat + T Gamma_1 e_p), phi_1 = 1
        bound = prm.d_p0_max_pa_per_s
        self.d_p0_hat = min(bound, max(-bound, self.d_p0_hat + t * prm.gamma_d_per_s * e_p))
        if not prm.adapt_cq:
            return
        # Step 2: filter both sides of Eq. (5) with H(s) = 1/(tau s + 1) (exact discretisation)
        tau = prm.rls_filter_time_constant_s
        if self._filter_weight[0] != tau:
            self._filter_weight = (tau, 1.0 - math.exp(-t / tau))  # exact discretisation of H(s)
        w = self._filter_weight[1]
        phi = self._regressor(self._last_voltage, gains, volume)
        known = self.model.alpha * p_b * self.chamber.piston_area_m2 * v / volume
        if math.isnan(self._p_f):
            self._p_f = p_b
        self._p_f += w * (p_b - self._p_f)
        self._known_f += w * (known - self._known_f)
        self._phi_f = [f + w * (x - f) for f, x in zip(self._phi_f, phi, strict=True)]
        # y = H[dp_b/dt] - H[known] = (p_b - H[p_b]) / tau - H[known], Eq. (19)
        y = (p_b - self._p_f) / tau - self._known_f
        self.rls.update(np.array(self._phi_f) / REGRESSION_SCALE_PA_PER_S, y / REGRESSION_SCALE_PA_PER_S, t)

    def _plausible(self, p_b: float, p_s: float, x: float, v: float, p_d: float, dp_d: float) -> bool:
        """Inputs a working rig can produce: absolute pressures in (0, 100 MPa], the carriage
        within a stroke of its travel, speeds and pressure rates below 100 m/s and 1e9 Pa/s."""
        stroke = self.chamber.stroke_m
        return (0.0 < p_b <= PLAUSIBLE_PRESSURE_PA and 0.0 < p_s <= PLAUSIBLE_PRESSURE_PA
                and 0.0 < p_d <= PLAUSIBLE_PRESSURE_PA and -stroke <= x <= 2.0 * stroke
                and abs(v) <= 100.0 and abs(dp_d) <= 1e9)

    def _safe_output(self) -> ArcOutput:
        """Closed centre, saturated flag set: the answer to a non-finite or impossible input."""
        beta = self.rls.beta
        return ArcOutput(self._fallback, True, math.nan, 0.0, 0.0, 0.0, 0.0, self.d_p0_hat,
                         (float(beta[0]), float(beta[1]), float(beta[2])),
                         (float(beta[3]), float(beta[4]), float(beta[5])), 0.0)

"""Adaptive robust pressure controller of chamber B (seed Section 2, Eq. 5-22, Fig. 3).

Step 1, Eq. (8)-(12), with V_b = V_b0 + A_b (L - x) and e_p = p_b - p_bd:

.. math::

    q_{md} &= q_{mda} + q_{mds1} + q_{mds2}\\\\
    q_{mda} &= -\\alpha\\frac{p_b A_b}{R T_s}\\dot x - \\frac{V_b}{R T_s}\\hat d_{p0}
              + \\frac{V_b}{R T_s}\\dot p_{bd}\\\\
    q_{mds1} &= -k_p e_p \\frac{V_b}{R T_s}, \\qquad
    q_{mds2} = -k_{s1}\\,\\mathrm{sat}(e_p/\\eta)\\frac{V_b}{R T_s}

(the seed's Eq. 12 lost the function name; a boundary-layer saturation satisfies Eq. 14), and
Eq. (16)-(18): d/dt d_p0_hat = Proj(Gamma_1 psi(e_p)), where psi(e) = e is the seed's law and
``gamma_d_small_error_ratio`` < 1 integrates errors inside ``gamma_d_error_scale_pa`` (the sensor's
noise, at rest) more slowly (:mod:`pneumatic_arc.control.error_schedule`). The robust gain of
Eq. (12) grows with the size of the model compensation, as Yao's ARC needs it to dominate a flow
error that grows with the flow: k_s1 becomes h = k_s1 + delta/(1-delta) |q_mda| R T_s / V_b for a relative flow error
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
and the fitted A_e(u) map; clamp to 0..10 V and report saturation. The seed's valve is static; a
real spool has play, so the voltage solved for is where the spool must be, and the command sent
is the inverse of that play (``valve_hysteresis_v``, measured on the flow bench;
:mod:`pneumatic_arc.control.backlash`, 0 sends the voltage unchanged).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from plant_sim.param_spec import ParameterError, param, validate
from pneumatic_arc.control import backlash, error_schedule, low_pass
from pneumatic_arc.control.area_map import AreaMap, grid_areas, grid_invert
from pneumatic_arc.control.chamber_model import ChamberModel
from pneumatic_arc.control.flow_model import FlowModelParams, path_gain_of
from pneumatic_arc.control.rls import ProjectedLeastSquares, least_squares_step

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
    gamma_d_small_error_ratio: float = error_schedule.ratio_param('d_p0_hat')
    gamma_d_error_scale_pa: float = error_schedule.scale_param('d_p0_hat')
    flow_error_bound: float = param(0.0, unit='1', lo=0.0, hi=0.9,
                                    doc='bound delta on the relative error of the delivered flow: the robust gain '
                                        'grows by delta/(1-delta) |dp/dt of q_mda| (docs/equations.md)')
    feedforward_lead_s: float = param(0.0, unit='s', lo=0.0, hi=0.05,
                                      doc='q_mda takes dp_bd/dt this far ahead (rounded to periods): leads the '
                                          'lag of spool, sensor and filter (docs/equations.md)')
    valve_hysteresis_v: float = backlash.width_param()
    valve_play_reversal_v: float = backlash.reversal_param()
    valve_play_decision_time_constant_s: float = backlash.decision_param()
    valve_play_reversal_noise_ratio: float = backlash.noise_ratio_param()
    valve_play_noise_time_constant_s: float = backlash.noise_time_constant_param()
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

    def small_signal_loop(self) -> tuple[float, float]:
        """(k [1/s], g [1/s^2]) of the loop linearised at rest, e' = -k e_m - (d_p0_hat - d_p0),
        d/dt d_p0_hat = g e_m: k = k_p + k_s1/eta (inside the boundary layer) and g = Gamma_1 times
        ``gamma_d_small_error_ratio`` (errors well inside ``gamma_d_error_scale_pa``)."""
        return (self.k_p_per_s + self.k_s1_pa_per_s / self.eta_pa,
                self.gamma_d_per_s * self.gamma_d_small_error_ratio)

    def noise_bandwidth_hz(self) -> float:
        """The bandwidth B [Hz] through which the loop, linearised at rest, passes the sensor's noise
        into the true pressure (docs/equations.md, "What the sensor noise costs"): with (k, g) of
        :meth:`small_signal_loop`, T(s) = (k s + g)/(s^2 + k s + g) and

            B = integral_0^inf |T(j 2 pi f)|^2 df = (k^2 + g) / (4 k),

        so white noise of std sigma << the error scale, sampled every T_s, gives a true error of
        variance 2 sigma^2 T_s B."""
        k, g = self.small_signal_loop()
        if k <= 0.0:
            return math.inf
        return (k * k + g) / (4.0 * k)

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


# --- the compiled step: slots of the packed constants, the state vector and the output ---------
(P_KP, P_KS1, P_ETA, P_GAMMA_D, P_DELTA, P_DP0_MAX, P_ADAPT, P_TAU, P_FORGETTING, P_NORMALISATION, P_GAIN_LIMIT,
 P_PERIOD, P_R, P_TS, P_ALPHA, P_ALPHA_IN, P_ALPHA_OUT, P_B, P_LAM, P_CHOKED, P_EDGE, P_AREA, P_V0, P_STROKE,
 P_P_AMB, P_PLAY, P_REVERSAL, P_RATIO, P_SCALE, P_DECISION, P_NOISE_RATIO, P_NOISE_W) = range(32)
N_CONSTANTS = 32
X_DP0, X_PF, X_KNOWNF, X_LAST_V, X_FALLBACK, X_FILTER_TAU, X_FILTER_W, X_EPS, X_SIDE, X_DECIDED, X_NOISE = range(11)
"""X_LAST_V is where the spool is (the last command behind the model of its play), X_SIDE the
side of the play the command sits on, X_DECIDED the low-passed voltage the side is decided on,
X_NOISE its mean change a period (the reversal's noise part)."""
X_PHI = 11
"""phi_f, the filtered regressor, fills slots 11..17 of the state vector."""
N_STATE = X_PHI + 7
(O_VOLTAGE, O_SATURATED, O_ERROR, O_Q_MD, O_Q_MDA, O_Q_MDS1, O_Q_MDS2, O_DP0, O_CQ_IN, O_CQ_OUT,
 O_AREA) = 0, 1, 2, 3, 4, 5, 6, 7, 8, 11, 14
N_OUTPUT = 15
"""ArcOutput as a vector: the two C_q triplets fill slots 8-10 and 11-13."""


def constants(params: ArcParams, chamber: ChamberModel, model: FlowModelParams, period_s: float) -> np.ndarray:
    """Gains, the flow model and the chamber's geometry packed for :func:`arc_step`."""
    c = np.empty(N_CONSTANTS)
    c[P_KP], c[P_KS1], c[P_ETA] = params.k_p_per_s, params.k_s1_pa_per_s, params.eta_pa
    c[P_GAMMA_D], c[P_DELTA], c[P_DP0_MAX] = params.gamma_d_per_s, params.flow_error_bound, params.d_p0_max_pa_per_s
    c[P_ADAPT], c[P_TAU] = float(params.adapt_cq), params.rls_filter_time_constant_s
    c[P_FORGETTING], c[P_NORMALISATION] = params.rls_forgetting_per_s, params.rls_normalisation
    c[P_GAIN_LIMIT], c[P_PERIOD] = params.rls_gain_limit, period_s
    c[P_R], c[P_TS] = model.gas_constant_j_per_kg_k, chamber.supply_temperature_k
    c[P_ALPHA], c[P_ALPHA_IN], c[P_ALPHA_OUT] = model.alpha, model.alpha_in, model.alpha_out
    c[P_B], c[P_LAM] = model.critical_ratio, model.laminar_ratio
    c[P_CHOKED], c[P_EDGE] = model.choked_flow_parameter, model.laminar_edge_root
    c[P_AREA], c[P_V0], c[P_STROKE] = chamber.piston_area_m2, chamber.dead_volume_m3, chamber.stroke_m
    c[P_P_AMB], c[P_PLAY] = chamber.ambient_pressure_pa, params.valve_hysteresis_v
    c[P_REVERSAL] = params.valve_play_reversal_v
    c[P_DECISION] = low_pass.weight(params.valve_play_decision_time_constant_s, period_s)
    c[P_NOISE_RATIO] = params.valve_play_reversal_noise_ratio
    c[P_NOISE_W] = low_pass.weight(params.valve_play_noise_time_constant_s, period_s)
    c[P_RATIO], c[P_SCALE] = params.gamma_d_small_error_ratio, params.gamma_d_error_scale_pa
    return c


@njit(cache=True, error_model='numpy')
def _plausible(p_b: float, p_s: float, x: float, v: float, p_d: float, dp_d: float, stroke: float) -> bool:
    """Inputs a working rig can produce: all finite, absolute pressures in (0, 100 MPa], the
    carriage within a stroke of its travel, speeds and pressure rates below 100 m/s and 1e9 Pa/s."""
    for value in (p_b, p_s, x, v, p_d, dp_d):
        if not math.isfinite(value):
            return False
    return (0.0 < p_b <= PLAUSIBLE_PRESSURE_PA and 0.0 < p_s <= PLAUSIBLE_PRESSURE_PA
            and 0.0 < p_d <= PLAUSIBLE_PRESSURE_PA and -stroke <= x <= 2.0 * stroke
            and abs(v) <= 100.0 and abs(dp_d) <= 1e9)


@njit(cache=True, error_model='numpy')
def arc_step(c: np.ndarray, x: np.ndarray, beta: np.ndarray, gamma: np.ndarray, lower: np.ndarray,
             upper: np.ndarray, grid: np.ndarray, pressure_pa: float, supply_pressure_pa: float, position_m: float,
             velocity_m_per_s: float, desired_pa: float, desired_rate_pa_per_s: float, out: np.ndarray) -> None:
    """One control period (module docstring): Steps 1-3 into ``out``, then the adaptation laws
    update the state ``x`` and the least squares' ``beta``, ``gamma`` in place."""
    p_b, p_s, pos, v = pressure_pa, supply_pressure_pa, position_m, velocity_m_per_s
    if not _plausible(p_b, p_s, pos, v, desired_pa, desired_rate_pa_per_s, c[P_STROKE]):
        # closed centre, saturated flag set: the answer to a non-finite or impossible input
        out[O_VOLTAGE], out[O_SATURATED], out[O_ERROR] = x[X_FALLBACK], 1.0, math.nan
        out[O_Q_MD] = out[O_Q_MDA] = out[O_Q_MDS1] = out[O_Q_MDS2] = out[O_AREA] = 0.0
        out[O_DP0] = x[X_DP0]
        out[O_CQ_IN:O_CQ_IN + 6] = beta[:6]
        x[X_LAST_V] = backlash.spool_after(x[X_LAST_V], x[X_FALLBACK], c[P_PLAY])
        return
    stroke = c[P_STROKE]
    volume = c[P_V0] + c[P_AREA] * (stroke - max(0.0, min(stroke, pos)))  # V_b = V_b0 + A_b (L - x)
    rt = c[P_R] * c[P_TS]
    vb_rt = volume / rt
    e_p = p_b - desired_pa
    # Eq. (9): q_mda = -a p_b A_b xdot/(R T_s) - V_b/(R T_s) d_p0_hat + V_b/(R T_s) dp_bd/dt
    q_mda = -c[P_ALPHA] * p_b * c[P_AREA] * v / rt - vb_rt * x[X_DP0] + vb_rt * desired_rate_pa_per_s
    # Eq. (11): q_mds1 = -k_p e_p V_b/(R T_s)
    q_mds1 = -c[P_KP] * e_p * vb_rt
    # Eq. (12) with a gain that dominates a flow error of up to delta: q_mds2 = -h sat(e_p/eta) V_b/(R T_s),
    # h = k_s1 + delta/(1 - delta) |q_mda| R T_s / V_b
    delta = c[P_DELTA]
    h = c[P_KS1] + delta / (1.0 - delta) * abs(q_mda) / vb_rt
    q_mds2 = -h * max(-1.0, min(1.0, e_p / c[P_ETA])) * vb_rt
    q_md = q_mda + q_mds1 + q_mds2
    # Step 3: q_m(u) = a_in A_in(u) C_q,in C_m p_s/sqrt(T) - a_out A_out(u) C_q,out C_m p_b/sqrt(T) = q_md
    g_in, pr_in = path_gain_of(p_s, p_b, c[P_TS], c[P_B], c[P_LAM], c[P_CHOKED], c[P_EDGE])
    g_out, pr_out = path_gain_of(p_b, c[P_P_AMB], c[P_TS], c[P_B], c[P_LAM], c[P_CHOKED], c[P_EDGE])
    # C_q = a0 + a1 p_r + a2 p_r^2, Eq. (4)
    c_in = c[P_ALPHA_IN] * (beta[0] + beta[1] * pr_in + beta[2] * pr_in**2) * g_in
    c_out = c[P_ALPHA_OUT] * (beta[3] + beta[4] * pr_out + beta[5] * pr_out**2) * g_out
    voltage, saturated = grid_invert(grid, q_md, c_in, c_out)
    a_in, a_out = grid_areas(grid, voltage)
    # the command that puts the spool, behind its play, at that voltage
    command, x[X_SIDE], x[X_DECIDED], x[X_NOISE] = backlash.inverse(
        x[X_LAST_V], x[X_SIDE], x[X_DECIDED], x[X_NOISE], voltage, c[P_PLAY], c[P_REVERSAL], c[P_DECISION],
        c[P_NOISE_RATIO], c[P_NOISE_W])
    out[O_VOLTAGE], out[O_SATURATED], out[O_ERROR] = command, 1.0 if saturated else 0.0, e_p
    out[O_Q_MD], out[O_Q_MDA], out[O_Q_MDS1], out[O_Q_MDS2] = q_md, q_mda, q_mds1, q_mds2
    out[O_AREA] = a_in if voltage >= 5.0 else a_out
    _adapt(c, x, beta, gamma, lower, upper, grid, e_p, p_b, v, volume, g_in, pr_in, g_out, pr_out)
    # the estimates after this period's adaptation (those the next period's command will use)
    out[O_DP0] = x[X_DP0]
    out[O_CQ_IN:O_CQ_IN + 6] = beta[:6]
    x[X_LAST_V] = backlash.spool_after(x[X_LAST_V], command, c[P_PLAY])


@njit(cache=True, error_model='numpy')
def _adapt(c: np.ndarray, x: np.ndarray, beta: np.ndarray, gamma: np.ndarray, lower: np.ndarray,
           upper: np.ndarray, grid: np.ndarray, e_p: float, p_b: float, v: float, volume: float, g_in: float,
           pr_in: float, g_out: float, pr_out: float) -> None:
    t = c[P_PERIOD]
    # Eq. (16)-(17): d_p0_hat <- Proj(d_p0_hat + T Gamma_1 psi(e_p)), phi_1 = 1, psi scheduled on the
    # error (control/error_schedule.py; psi(e) = e where gamma_d_small_error_ratio = 1, the seed's law)
    bound = c[P_DP0_MAX]
    rate = c[P_GAMMA_D] * error_schedule.scheduled(e_p, c[P_RATIO], c[P_SCALE])
    x[X_DP0] = min(bound, max(-bound, x[X_DP0] + t * rate))
    if c[P_ADAPT] < 0.5:
        return
    # Step 2: filter both sides of Eq. (5) with H(s) = 1/(tau s + 1) (exact discretisation)
    tau = c[P_TAU]
    if x[X_FILTER_TAU] != tau:
        x[X_FILTER_TAU], x[X_FILTER_W] = tau, low_pass.weight(tau, t)
    w = x[X_FILTER_W]
    # phi of Eq. (19): dp_b/dt's flow terms per coefficient [Pa/s] at the last period's voltage
    a_in, a_out = grid_areas(grid, x[X_LAST_V])
    rt_v = c[P_R] * c[P_TS] / volume
    w_in = rt_v * c[P_ALPHA_IN] * a_in * g_in
    w_out = -rt_v * c[P_ALPHA_OUT] * a_out * g_out
    # the last entry is the regression's own constant offset (in Pa/s), see the module docstring
    phi = (w_in, w_in * pr_in, w_in * pr_in**2, w_out, w_out * pr_out, w_out * pr_out**2, REGRESSION_SCALE_PA_PER_S)
    known = c[P_ALPHA] * p_b * c[P_AREA] * v / volume
    if math.isnan(x[X_PF]):
        x[X_PF] = p_b
    x[X_PF] += w * (p_b - x[X_PF])
    x[X_KNOWNF] += w * (known - x[X_KNOWNF])
    scaled = np.empty(7)
    for i in range(7):
        f = x[X_PHI + i]
        x[X_PHI + i] = f + w * (phi[i] - f)
        scaled[i] = x[X_PHI + i] / REGRESSION_SCALE_PA_PER_S
    # y = H[dp_b/dt] - H[known] = (p_b - H[p_b]) / tau - H[known], Eq. (19)
    y = (p_b - x[X_PF]) / tau - x[X_KNOWNF]
    eps = least_squares_step(beta, gamma, scaled, y / REGRESSION_SCALE_PA_PER_S, t, lower, upper,
                             c[P_FORGETTING], c[P_NORMALISATION], c[P_GAIN_LIMIT])
    if math.isfinite(eps):
        x[X_EPS] = eps


class ArcController:
    """ARC for chamber B, one call per control period (module docstring; the step is :func:`arc_step`)."""

    def __init__(self, params: ArcParams, chamber: ChamberModel, area_map: AreaMap, model: FlowModelParams,
                 period_s: float) -> None:
        self.chamber = chamber
        self.area_map = area_map
        self.model = model
        self.period_s = period_s
        init = params.vector('cq_initial')
        offset_bound = params.d_p0_max_pa_per_s / REGRESSION_SCALE_PA_PER_S
        self.rls = ProjectedLeastSquares(
            np.concatenate([init, init, [0.0]]),
            np.concatenate([params.vector('cq_lower')] * 2 + [[-offset_bound]]),
            np.concatenate([params.vector('cq_upper')] * 2 + [[offset_bound]]),
            initial_gain=params.rls_initial_gain, forgetting_per_s=params.rls_forgetting_per_s,
            normalisation=params.rls_normalisation, gain_limit=params.rls_gain_limit)
        self.state = initial_state()
        self.set_params(params)
        self._out = np.zeros(N_OUTPUT)

    def set_params(self, params: ArcParams) -> None:
        """Apply new gains from the next step on (estimates and filters are kept)."""
        self.params = params
        self.rls.forgetting_per_s = params.rls_forgetting_per_s
        self.rls.normalisation = params.rls_normalisation
        self.rls.gain_limit = params.rls_gain_limit
        self.constants = constants(params, self.chamber, self.model, self.period_s)

    def lead_step(self, step: int, period_s: float, last_step: int) -> int:
        """The period whose dp_bd/dt the model compensation of ``step`` takes (:meth:`ArcParams.lead_step`)."""
        return self.params.lead_step(step, period_s, last_step)

    @property
    def d_p0_hat(self) -> float:
        """The lumped disturbance estimate d_p0_hat of Eq. (16) [Pa/s]."""
        return float(self.state[X_DP0])

    def step(self, pressure_pa: float, supply_pressure_pa: float, position_m: float, velocity_m_per_s: float,
             desired_pa: float, desired_rate_pa_per_s: float) -> ArcOutput:
        """One control period: Steps 1-3, then the adaptation laws for the next period.
        ``desired_rate_pa_per_s`` is dp_bd/dt at the lead's period (:meth:`ArcParams.lead_step`)."""
        rls, out = self.rls, self._out
        arc_step(self.constants, self.state, rls.beta, rls.gamma, rls.lower, rls.upper, self.area_map.grid,
                 float(pressure_pa), float(supply_pressure_pa), float(position_m), float(velocity_m_per_s),
                 float(desired_pa), float(desired_rate_pa_per_s), out)
        rls.prediction_error = float(self.state[X_EPS])
        return output_of(out)


def initial_state() -> np.ndarray:
    """The state vector before the first step: no disturbance estimate, filters unset, valve centred."""
    x = np.zeros(N_STATE)
    x[X_PF] = math.nan  # set from the first pressure the controller sees
    x[X_FILTER_TAU] = math.nan  # the filter weight is computed at the first step
    x[X_LAST_V] = x[X_FALLBACK] = x[X_DECIDED] = 5.0
    x[X_SIDE] = 1.0
    return x


def output_of(out: np.ndarray) -> ArcOutput:
    """An :class:`ArcOutput` from the output vector of :func:`arc_step`."""
    v = out.tolist()
    return ArcOutput(v[O_VOLTAGE], v[O_SATURATED] > 0.5, v[O_ERROR], v[O_Q_MD], v[O_Q_MDA], v[O_Q_MDS1], v[O_Q_MDS2],
                     v[O_DP0], (v[8], v[9], v[10]), (v[11], v[12], v[13]), v[O_AREA])

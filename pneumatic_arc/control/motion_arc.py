"""Adaptive robust motion control of the carriage through valve A (Yao's backstepping ARC, after the seed).

Step 1, the force the carriage needs. With the position error e = x - x_d, the sliding variable
s = e' + k1 e and the carriage m x'' = A (p_a - p_b) - b x' - F_f(x') - F_l + Delta (viscous
friction, a Coulomb friction that rises to a static level at rest, a constant load, the rest
Delta), the desired force is Yao's desired compensation ARC (the model's regressor on the
reference, so sensor noise does not reach it):

.. math::

    F_d = \\hat m (a_d - k_1 \\dot e) + \\hat b v_d + (\\hat F_c + \\hat F_s e^{-(\\hat v/v_s)^2}) S(v_f) + \\hat F_l
          - k_s s - h\\,\\mathrm{sat}(s/\\phi),
    \\qquad S(v) = \\tanh(v / v_t),\\quad v_f = v_d + \\tau_f a_d,

the model compensation, a linear robust feedback k_s and a robust term h that dominates a bounded
rest (|Delta| + the estimates' error <= h outside the layer phi). The friction is compensated on
the reference's velocity v_f, led by tau_f (``friction_lead_s``: the sign turns that much before
v_d does, so chamber A's pressure is turning when the carriage reverses), and the static excess
F_s (Stribeck's, ``stribeck_velocity_m_per_s``) only while the estimated velocity is small: it
breaks the carriage loose and is gone once it slides. Where the reference is at rest, S is
the direction toward the target instead (:func:`pneumatic_arc.control.motion_common.friction_sign`),
so the compensation breaks a carriage that stuck short of its target loose toward it. The
estimates theta = [m, b, F_c, F_s, F_l] adapt by projection on known bounds, theta' =
Proj(-Gamma phi s), phi = [a_d - k1 e', v_d, S(v_f), e^{-(v/v_s)^2} S(v_f), 1]: from V = m s^2 / 2
+ theta~^T Gamma^-1 theta~ / 2 the adaptation cancels the estimates' error term s phi^T theta~
(docs/equations.md, "Closed-loop motion").

Step 2, the pressure chamber A needs, given chamber B's: p_ad = p_b + F_d / A, and its rate from
the calculable part of F_d' (the reference's jerk, the estimated acceleration x''; the estimates'
own change left to the robust terms):

.. math::

    \\dot p_{ad} = \\dot p_b + \\big(\\hat m (j_d - k_1 \\ddot e) + \\hat b a_d + \\hat F_c S'(v_d) a_d
        - (k_s + h'/\\phi)(\\ddot e + k_1 \\dot e)\\big) / A,

h' = h inside the boundary layer, 0 outside; p_ad is held within [ambient, supply], what chamber A
can reach (its rate 0 and the period flagged saturated where it is held). The backstepping's
coupling term -k_c s in the pressure rate asked for cancels the cross term A e_pa s of
d/dt(V + w e_pa^2 / 2) (k_c = A / w).

Step 3, valve A's voltage: chamber A's pressure tracks p_ad by the seed's ARC of chamber B
(Eq. 8-22: the same flow model, area map, C_q estimation, lumped-disturbance adaptation, robust
terms and inverse of the spool's play, :func:`pneumatic_arc.control.arc.arc_step`), with chamber
A's geometry: V_a = V_0 + A x is chamber B's V_b at the mirrored position L - x, and chamber A's
volume change term -a p_a A x'/V_a is chamber B's at the mirrored velocity -x'. So the step hands
it L - x and -x', and nothing of the seed's law is written twice.

The state comes from the estimator: chamber A's pressure and rate as chamber B's (a Kalman filter
each), the carriage's position, velocity and acceleration from its own filter
(:mod:`pneumatic_arc.estimation.carriage_kalman`); the reference is clamped to the software end
positions and "motion complete" is kept (:mod:`pneumatic_arc.control.motion_common`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

from plant_sim.param_spec import ParameterError, describe, param, validate
from pneumatic_arc.control import arc as arc_law
from pneumatic_arc.control import backlash, motion_common
from pneumatic_arc.control import period_inputs as pi
from pneumatic_arc.control.area_map import AreaMap
from pneumatic_arc.control.chamber_model import ChamberModel
from pneumatic_arc.control.flow_model import FlowModelParams
from pneumatic_arc.control.rls import ProjectedLeastSquares


def _pressure(name: str, default: Any) -> Any:
    """A field of chamber A's pressure loop: ArcParams' ``name`` (unit, range, doc) with its own default."""
    meta = describe(arc_law.ArcParams, name)
    return param(default, unit=meta['unit'], lo=meta['lo'], hi=meta['hi'], lo_open=meta['lo_open'],
                 doc=f"chamber A's pressure loop: {meta['doc']}")


PRESSURE_FIELDS = ('k_p_per_s', 'k_s1_pa_per_s', 'eta_pa', 'gamma_d_per_s', 'gamma_d_small_error_ratio',
                   'gamma_d_error_scale_pa', 'flow_error_bound', 'd_p0_max_pa_per_s', 'adapt_cq', 'cq_initial',
                   'cq_lower', 'cq_upper', 'rls_initial_gain', 'rls_forgetting_per_s', 'rls_normalisation',
                   'rls_gain_limit', 'rls_filter_time_constant_s')
"""The fields of ArcParams chamber A's loop has, each as ``pressure_<name>``."""
PLAY_FIELDS = ('valve_hysteresis_v', 'valve_play_reversal_v', 'valve_play_decision_time_constant_s',
               'valve_play_reversal_noise_ratio', 'valve_play_noise_time_constant_s')
"""Valve A's play and its inverse, as ArcParams names them."""


@dataclass(frozen=True)
class MotionArcParams:
    """Gains, bounds and adaptation of the motion ARC (module docstring)."""

    position_gain_per_s: float = param(30.0, unit='1/s', lo=0.0, lo_open=True, hi=1e4,
                                       doc='k1 of the sliding variable s = e\' + k1 e')
    sliding_gain_n_s_per_m: float = param(50.0, unit='N s/m', lo=0.0, hi=1e6, doc='linear robust feedback k_s on s')
    robust_gain_n: float = param(0.1, unit='N', lo=0.0, hi=1e5, doc='robust term h: the bound of what the model misses')
    boundary_layer_m_per_s: float = param(0.005, unit='m/s', lo=0.0, lo_open=True, hi=10.0,
                                          doc='boundary layer phi of sat(s/phi)')
    coupling_pa_per_m: float = param(0.0, unit='Pa/m', lo=0.0, hi=1e9,
                                     doc="backstepping's coupling k_c: the pressure rate asked for less k_c s")
    friction_smoothing_m_per_s: float = param(0.005, unit='m/s', lo=1e-5, hi=1.0,
                                              doc='v_t of S(v) = tanh(v / v_t), the Coulomb friction\'s sign')
    friction_lead_s: float = param(0.0, unit='s', lo=0.0, hi=0.1,
                                   doc='tau_f: the friction compensated on v_d + tau_f a_d (its sign turns ahead)')
    stribeck_velocity_m_per_s: float = param(0.01, unit='m/s', lo=1e-5, hi=1.0,
                                             doc="v_s: the static excess compensated as e^-(v/v_s)^2 of the "
                                                 'estimated velocity')
    mass_adaptation_kg_s2_per_m2: float = param(0.0, unit='kg s^2/m^2', lo=0.0, hi=1e6,
                                                doc="Gamma of the moving mass's estimate")
    viscous_adaptation_n_s2_per_m3: float = param(0.0, unit='N s^2/m^3', lo=0.0, hi=1e9,
                                                  doc="Gamma of the viscous friction's estimate")
    coulomb_adaptation_n_per_m: float = param(100.0, unit='N/m', lo=0.0, hi=1e9,
                                              doc="Gamma of the Coulomb friction's estimate")
    static_adaptation_n_per_m: float = param(100.0, unit='N/m', lo=0.0, hi=1e9,
                                             doc="Gamma of the static friction's excess over Coulomb's")
    load_adaptation_n_per_m: float = param(1.0e4, unit='N/m', lo=0.0, hi=1e9,
                                           doc="Gamma of the load's estimate (a lumped disturbance force)")
    mass_min_kg: float = param(0.1, unit='kg', lo=0.0, lo_open=True, hi=1e3, doc='projection: lower bound of m')
    mass_max_kg: float = param(20.0, unit='kg', lo=0.0, lo_open=True, hi=1e3, doc='projection: upper bound of m')
    viscous_max_ns_per_m: float = param(1000.0, unit='N s/m', lo=0.0, hi=1e6,
                                        doc='projection: upper bound of b (lower: 0)')
    coulomb_max_n: float = param(300.0, unit='N', lo=0.0, hi=1e5, doc='projection: upper bound of F_c (lower: 0)')
    static_max_n: float = param(300.0, unit='N', lo=0.0, hi=1e5, doc='projection: upper bound of F_s (lower: 0)')
    load_max_n: float = param(300.0, unit='N', lo=0.0, hi=1e5, doc='projection: |F_l| at most this')
    pressure_lead_s: float = param(0.0, unit='s', lo=0.0, hi=0.05,
                                   doc="chamber A's pressure loop tracks p_ad + lead p_ad': leads the lag of spool, "
                                       'tube and filter')
    complete_band_m: float = motion_common.band_param()
    complete_time_s: float = motion_common.time_param()
    rest_dead_zone_m: float = motion_common.dead_zone_param()
    rest_friction_band_m: float = motion_common.rest_band_param()
    pressure_k_p_per_s: float = _pressure('k_p_per_s', 60.0)
    pressure_k_s1_pa_per_s: float = _pressure('k_s1_pa_per_s', 2.0e4)
    pressure_eta_pa: float = _pressure('eta_pa', 2000.0)
    pressure_gamma_d_per_s: float = _pressure('gamma_d_per_s', 200.0)
    pressure_gamma_d_small_error_ratio: float = _pressure('gamma_d_small_error_ratio', 1.0)
    pressure_gamma_d_error_scale_pa: float = _pressure('gamma_d_error_scale_pa', 1000.0)
    pressure_flow_error_bound: float = _pressure('flow_error_bound', 0.0)
    pressure_d_p0_max_pa_per_s: float = _pressure('d_p0_max_pa_per_s', 3.0e5)
    pressure_adapt_cq: bool = _pressure('adapt_cq', True)
    pressure_cq_initial: str = _pressure('cq_initial', '1.0 0.0 0.0')
    pressure_cq_lower: str = _pressure('cq_lower', '0.6 -0.5 -0.5')
    pressure_cq_upper: str = _pressure('cq_upper', '1.4 0.5 0.5')
    pressure_rls_initial_gain: float = _pressure('rls_initial_gain', 10.0)
    pressure_rls_forgetting_per_s: float = _pressure('rls_forgetting_per_s', 0.2)
    pressure_rls_normalisation: float = _pressure('rls_normalisation', 1.0)
    pressure_rls_gain_limit: float = _pressure('rls_gain_limit', 100.0)
    pressure_rls_filter_time_constant_s: float = _pressure('rls_filter_time_constant_s', 0.02)
    valve_hysteresis_v: float = backlash.width_param()
    valve_play_reversal_v: float = backlash.reversal_param()
    valve_play_decision_time_constant_s: float = backlash.decision_param()
    valve_play_reversal_noise_ratio: float = backlash.noise_ratio_param()
    valve_play_noise_time_constant_s: float = backlash.noise_time_constant_param()

    def __post_init__(self) -> None:
        validate(self, 'MotionArcParams')
        if self.mass_min_kg > self.mass_max_kg:
            msg = (f'MotionArcParams: mass_min_kg = {self.mass_min_kg:g} kg is above mass_max_kg = '
                   f'{self.mass_max_kg:g} kg.')
            raise ParameterError(msg)
        self.pressure_params()  # chamber A's loop validates as ArcParams do (the C_q bounds)

    def pressure_params(self) -> arc_law.ArcParams:
        """Chamber A's pressure loop as the seed's ARC takes it (no feed-forward lead: p_ad is not previewed)."""
        values = {name: getattr(self, f'pressure_{name}') for name in PRESSURE_FIELDS}
        values.update({name: getattr(self, name) for name in PLAY_FIELDS})
        try:
            return arc_law.ArcParams(**values)
        except ParameterError as exc:
            raise ParameterError(str(exc).replace('ArcParams: ', 'MotionArcParams: pressure_')) from None

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) of theta = [m, b, F_c, F_s, F_l]: the projection's box."""
        return (np.array([self.mass_min_kg, 0.0, 0.0, 0.0, -self.load_max_n]),
                np.array([self.mass_max_kg, self.viscous_max_ns_per_m, self.coulomb_max_n, self.static_max_n,
                          self.load_max_n]))


# --- packed constants: the shared part, this law's, then chamber A's ARC --------------------------
N_THETA = 5
"""theta = [m, b, F_c, F_s, F_l]."""
(K_K1, K_KS, K_H, K_PHI, K_COUPLING, K_VT, K_LEAD, K_FRICTION_LEAD, K_STRIBECK, K_AREA, K_P_AMB, K_GAMMA, K_LO,
 K_HI) = (motion_common.N_COMMON_CONSTANTS + i for i in (0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 16, 21))
"""K_GAMMA, K_LO, K_HI: N_THETA values each."""
K_ARC = motion_common.N_COMMON_CONSTANTS + 26
N_CONSTANTS = K_ARC + arc_law.N_CONSTANTS
# --- state: the shared part, theta, then chamber A's ARC ------------------------------------------
X_THETA = motion_common.N_COMMON_STATE
X_ARC = X_THETA + N_THETA
N_STATE = X_ARC + arc_law.N_STATE
# --- outputs ---------------------------------------------------------------------------------------
(O_VOLTAGE, O_SATURATED, O_ERROR, O_FORCE, O_P_AD, O_DP_AD, O_SLIDING, O_THETA, O_COMPLETE, O_CLAMPED) = (
    0, 1, 2, 3, 4, 5, 6, 7, 12, 13)
O_ARC = 16
"""Chamber A's ARC writes its own outputs (:mod:`pneumatic_arc.control.arc`'s ``O_*``) from this slot on."""
N_OUTPUT = O_ARC + arc_law.N_OUTPUT


def constants(params: MotionArcParams, chamber: ChamberModel, model: FlowModelParams, period_s: float,
              limits_m: tuple[float, float]) -> np.ndarray:
    """Everything :func:`motion_arc_step` reads, packed (module docstring)."""
    c = np.zeros(N_CONSTANTS)
    c[:motion_common.N_COMMON_CONSTANTS] = motion_common.common_constants(
        limits_m, params.complete_band_m, params.complete_time_s, period_s, params.rest_dead_zone_m,
        params.rest_friction_band_m)
    c[K_LEAD] = params.pressure_lead_s
    c[K_K1], c[K_KS], c[K_H] = params.position_gain_per_s, params.sliding_gain_n_s_per_m, params.robust_gain_n
    c[K_PHI], c[K_COUPLING], c[K_VT] = params.boundary_layer_m_per_s, params.coupling_pa_per_m, \
        params.friction_smoothing_m_per_s
    c[K_FRICTION_LEAD], c[K_STRIBECK] = params.friction_lead_s, params.stribeck_velocity_m_per_s
    c[K_GAMMA:K_GAMMA + N_THETA] = (params.mass_adaptation_kg_s2_per_m2, params.viscous_adaptation_n_s2_per_m3,
                                    params.coulomb_adaptation_n_per_m, params.static_adaptation_n_per_m,
                                    params.load_adaptation_n_per_m)
    lo, hi = params.bounds()
    c[K_LO:K_LO + N_THETA], c[K_HI:K_HI + N_THETA] = lo, hi
    c[K_AREA], c[K_P_AMB] = chamber.piston_area_m2, chamber.ambient_pressure_pa
    c[K_ARC:] = arc_law.constants(params.pressure_params(), chamber, model, period_s)
    return c


def initial_state(params: MotionArcParams, chamber: ChamberModel) -> np.ndarray:
    """The catalogue's mass and friction (Coulomb's, and the static excess over it) as the first estimates
    (within the bounds), no load; chamber A's ARC as it starts (:func:`pneumatic_arc.control.arc.initial_state`)."""
    x = np.zeros(N_STATE)
    x[:motion_common.N_COMMON_STATE] = motion_common.initial_common_state()
    lo, hi = params.bounds()
    x[X_THETA:X_THETA + N_THETA] = np.clip([chamber.moving_mass_kg, chamber.viscous_friction_ns_per_m,
                                            chamber.coulomb_friction_n,
                                            chamber.static_friction_n - chamber.coulomb_friction_n, 0.0], lo, hi)
    x[X_ARC:] = arc_law.initial_state()
    return x


@njit(cache=True, error_model='numpy')
def _force(c: np.ndarray, x: np.ndarray, e: float, de: float, dde: float, vel: float, v_d: float, a_d: float,
           j_d: float) -> tuple[float, float, float]:
    """(F_d [N], the calculable F_d' [N/s], s [m/s]) of Step 1 and 2 (module docstring); adapts theta."""
    k1, ks, h, phi, vt = c[K_K1], c[K_KS], c[K_H], c[K_PHI], c[K_VT]
    s = de + k1 * e
    a_r = a_d - k1 * de
    lead = c[K_FRICTION_LEAD]
    sign, sign_slope = motion_common.friction_sign(c, e, v_d, a_d, lead, vt)
    rest = math.exp(-(vel / c[K_STRIBECK]) ** 2)
    m, b, fc, fs, fl = x[X_THETA], x[X_THETA + 1], x[X_THETA + 2], x[X_THETA + 3], x[X_THETA + 4]
    ratio = s / phi
    inside = abs(ratio) < 1.0
    # F_d = m (a_d - k1 e') + b v_d + (F_c + F_s e^-(v/v_s)^2) S(v_f) + F_l - k_s s - h sat(s/phi)
    force = m * a_r + b * v_d + (fc + fs * rest) * sign + fl - ks * s - h * max(-1.0, min(1.0, ratio))
    # its calculable rate: m (j_d - k1 e'') + b a_d + (F_c + F_s e^..) S'(v_f) v_f' - (k_s + h'/phi)(e'' + k1 e')
    ds = dde + k1 * de
    rate = (m * (j_d - k1 * dde) + b * a_d + (fc + fs * rest) * sign_slope * (a_d + lead * j_d)
            - (ks + (h / phi if inside else 0.0)) * ds)
    # theta' = Proj(-Gamma phi s), phi = [a_d - k1 e', v_d, S(v_f), e^-(v/v_s)^2 S(v_f), 1]; not within the
    # dead zone at rest
    if not motion_common.integrating(c, e, v_d, a_d):
        return force, rate, s
    t = c[motion_common.K_PERIOD]
    regressor = (a_r, v_d, sign, rest * sign, 1.0)
    for i in range(N_THETA):
        j = X_THETA + i
        x[j] = min(c[K_HI + i], max(c[K_LO + i], x[j] - t * c[K_GAMMA + i] * regressor[i] * s))
    return force, rate, s


@njit(cache=True, error_model='numpy')
def motion_arc_step(c: np.ndarray, x: np.ndarray, beta: np.ndarray, gamma: np.ndarray, lower: np.ndarray,
                    upper: np.ndarray, grid: np.ndarray, inp: np.ndarray, out: np.ndarray) -> None:
    """One period (module docstring): Steps 1-3 into ``out``; theta and chamber A's ARC adapt in place."""
    x_d, v_d, a_d, j_d, clamped = motion_common.reference(c, x, inp)
    pos, vel, acc = inp[pi.X], inp[pi.V], inp[pi.A]
    e, de, dde = pos - x_d, vel - v_d, acc - a_d
    force, force_rate, s = _force(c, x, e, de, dde, vel, v_d, a_d, j_d)
    area = c[K_AREA]
    # Step 2: p_ad = p_b + F_d / A within what chamber A can reach
    p_ad = inp[pi.P_B] + force / area
    dp_ad = inp[pi.DP_B] + force_rate / area
    held = False
    p_lo, p_hi = c[K_P_AMB], inp[pi.P_S]
    if not p_ad >= p_lo or not p_ad <= p_hi:
        p_ad, dp_ad, held = min(max(p_ad, p_lo), p_hi), 0.0, True
    # Step 3: chamber A's pressure by the seed's ARC, at the mirrored position and velocity
    stroke = c[K_ARC + arc_law.P_STROKE]
    arc_out = out[O_ARC:O_ARC + arc_law.N_OUTPUT]
    # chamber A's loop tracks p_ad + lead p_ad' (and its rate less the coupling k_c s)
    arc_law.arc_step(c[K_ARC:], x[X_ARC:], beta, gamma, lower, upper, grid, inp[pi.P_A], inp[pi.P_S], stroke - pos,
                     -vel, p_ad + c[K_LEAD] * dp_ad, dp_ad - c[K_COUPLING] * s, arc_out)
    out[O_VOLTAGE] = arc_out[arc_law.O_VOLTAGE]
    out[O_SATURATED] = 1.0 if held or arc_out[arc_law.O_SATURATED] > 0.5 else 0.0
    out[O_ERROR], out[O_FORCE], out[O_P_AD], out[O_DP_AD], out[O_SLIDING] = e, force, p_ad, dp_ad, s
    out[O_THETA:O_THETA + N_THETA] = x[X_THETA:X_THETA + N_THETA]
    out[O_COMPLETE] = 1.0 if motion_common.complete(c, x, e, v_d, a_d) else 0.0
    out[O_CLAMPED] = 1.0 if clamped else 0.0


class MotionArcController:
    """The motion ARC for valve A, one call per control period (module docstring; the step is
    :func:`motion_arc_step`)."""

    def __init__(self, params: MotionArcParams, chamber: ChamberModel, area_map: AreaMap, model: FlowModelParams,
                 period_s: float, limits_m: tuple[float, float]) -> None:
        self.chamber, self.area_map, self.model, self.period_s, self.limits_m = (chamber, area_map, model, period_s,
                                                                                limits_m)
        pressure = params.pressure_params()
        init = pressure.vector('cq_initial')
        offset_bound = pressure.d_p0_max_pa_per_s / arc_law.REGRESSION_SCALE_PA_PER_S
        self.rls = ProjectedLeastSquares(
            np.concatenate([init, init, [0.0]]),
            np.concatenate([pressure.vector('cq_lower')] * 2 + [[-offset_bound]]),
            np.concatenate([pressure.vector('cq_upper')] * 2 + [[offset_bound]]),
            initial_gain=pressure.rls_initial_gain, forgetting_per_s=pressure.rls_forgetting_per_s,
            normalisation=pressure.rls_normalisation, gain_limit=pressure.rls_gain_limit)
        self.state = initial_state(params, chamber)
        self.set_params(params)

    def set_params(self, params: MotionArcParams) -> None:
        """New gains from the next step on (estimates and filters are kept)."""
        self.params = params
        pressure = params.pressure_params()
        self.rls.forgetting_per_s = pressure.rls_forgetting_per_s
        self.rls.normalisation = pressure.rls_normalisation
        self.rls.gain_limit = pressure.rls_gain_limit
        self.constants = constants(params, self.chamber, self.model, self.period_s, self.limits_m)

    def lead_step(self, step: int, period_s: float, last_step: int) -> int:
        """The motion ARC reads no pressure reference ahead."""
        return step

    def step(self, inp: np.ndarray) -> np.ndarray:
        """One period's outputs (the ``O_*`` slots) for its inputs (:mod:`~pneumatic_arc.control.period_inputs`)."""
        out = np.full(N_OUTPUT, math.nan)
        motion_arc_step(self.constants, self.state, self.rls.beta, self.rls.gamma, self.rls.lower, self.rls.upper,
                        self.area_map.grid, inp, out)
        return out


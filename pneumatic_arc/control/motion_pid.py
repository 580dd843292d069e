"""The comparator of the motion ARC: a state controller on valve A's voltage, as industrial pneumatic axes have it.

Position, velocity and acceleration feedback (the PVA state controller of pneumatic positioning),
an integral, and the reference's velocity, acceleration and friction as feed-forward, on the
same estimates the ARC gets (the carriage's Kalman filter: its velocity and acceleration are the
filtered derivatives, low-passed once more with ``derivative_filter_time_constant_s``):

    u = u_bias + P e + V e'_f + A e''_f + I + F_v v_d + F_a a_d + (F_c + F_s e^{-(v/v_s)^2}) tanh(v_f / v_t),
    e = x_d - x [mm],   I' = i e (with anti-windup),   v_f = v_d + tau_f a_d,

the friction fed forward on the reference's velocity led by tau_f (at rest, toward the target:
:func:`pneumatic_arc.control.motion_common.friction_sign`), its static excess F_s while the
estimated velocity v is small (the ARC's friction model, :mod:`pneumatic_arc.control.motion_arc`),

clamped to [u_clamp_min, u_clamp_max] V. Anti-windup as the pressure PID's (back-calculation
I' = i e + (u_sat - u)/T_t, or conditional integration); the integral clamped. A proportional
valve's dead band (no flow within a few tenths of a volt of the closed centre) is compensated by
a smooth jump of ``dead_band_v`` about u_bias, u <- u + d tanh((u - u_bias)/d_s); the command
sent is the inverse of the spool's play, as for every controller (:mod:`pneumatic_arc.control.backlash`).
The reference is clamped to the software end positions and "motion complete" kept as the ARC's
(:mod:`pneumatic_arc.control.motion_common`). Tuned by the same procedure, budget and cost as the
ARC (:mod:`pneumatic_arc.experiment.tuning`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from plant_sim.param_spec import ParameterError, param, validate
from pneumatic_arc.control import backlash, low_pass, motion_common
from pneumatic_arc.control import period_inputs as pi
from pneumatic_arc.control.pid import ANTIWINDUP_STRATEGIES


@dataclass(frozen=True)
class MotionPidParams:
    """Gains and limits of the motion state controller."""

    p_v_per_mm: float = param(0.2, unit='V/mm', lo=0.0, hi=1e3, doc='position feedback P')
    i_v_per_mm_s: float = param(0.5, unit='V/(mm s)', lo=0.0, hi=1e5, doc='integral gain')
    d_v_s_per_mm: float = param(0.005, unit='V s/mm', lo=0.0, hi=1e2, doc='velocity feedback V')
    a_v_s2_per_mm: float = param(0.0, unit='V s^2/mm', lo=0.0, hi=1e1, doc='acceleration feedback A')
    velocity_feedforward_v_s_per_m: float = param(5.0, unit='V s/m', lo=0.0, hi=1e3, doc='F_v: v_d feed-forward')
    acceleration_feedforward_v_s2_per_m: float = param(0.0, unit='V s^2/m', lo=0.0, hi=1e2,
                                                       doc='F_a: a_d feed-forward')
    friction_feedforward_v: float = param(0.0, unit='V', lo=0.0, hi=5.0,
                                          doc='F_c: the Coulomb friction fed forward, F_c tanh(v_d / v_t)')
    friction_smoothing_m_per_s: float = param(0.005, unit='m/s', lo=1e-5, hi=1.0, doc='v_t of tanh(v_f / v_t)')
    static_feedforward_v: float = param(0.0, unit='V', lo=0.0, hi=5.0,
                                        doc="F_s: the static friction's excess fed forward while the carriage is slow")
    friction_lead_s: float = param(0.0, unit='s', lo=0.0, hi=0.1,
                                   doc='tau_f: the friction fed forward on v_d + tau_f a_d (its sign turns ahead)')
    stribeck_velocity_m_per_s: float = param(0.01, unit='m/s', lo=1e-5, hi=1.0,
                                             doc='v_s: the static excess fed forward as e^-(v/v_s)^2 of the '
                                                 'estimated velocity')
    derivative_filter_time_constant_s: float = param(0.002, unit='s', lo=0.0, hi=1.0,
                                                     doc="low-pass on the estimated velocity's and acceleration's "
                                                         'errors (0: none)')
    dead_band_v: float = param(0.0, unit='V', lo=0.0, hi=2.0, doc="d: the valve's dead band jumped (0: none)")
    dead_band_smoothing_v: float = param(0.02, unit='V', lo=1e-4, hi=1.0, doc='d_s of the jump tanh((u - u_bias)/d_s)')
    i_clamp_max: float = param(3.0, unit='V', lo=-10.0, hi=10.0, doc='upper limit of the integral term')
    i_clamp_min: float = param(-3.0, unit='V', lo=-10.0, hi=10.0, doc='lower limit of the integral term')
    u_clamp_max: float = param(10.0, unit='V', lo=0.0, hi=10.0, doc='upper output limit')
    u_clamp_min: float = param(0.0, unit='V', lo=0.0, hi=10.0, doc='lower output limit')
    u_bias_v: float = param(5.0, unit='V', lo=0.0, hi=10.0, doc='output at zero error (the closed centre)')
    antiwindup_strategy: str = param('back_calculation', unit='',
                                     doc='none | back_calculation | conditional_integration')
    tracking_time_constant: float = param(0.05, unit='s', lo=1e-5, hi=100.0, lo_open=True,
                                          doc='T_t of back-calculation')
    complete_band_m: float = motion_common.band_param()
    complete_time_s: float = motion_common.time_param()
    rest_dead_zone_m: float = motion_common.dead_zone_param()
    rest_friction_band_m: float = motion_common.rest_band_param()
    valve_hysteresis_v: float = backlash.width_param()
    valve_play_reversal_v: float = backlash.reversal_param()
    valve_play_decision_time_constant_s: float = backlash.decision_param()
    valve_play_reversal_noise_ratio: float = backlash.noise_ratio_param()
    valve_play_noise_time_constant_s: float = backlash.noise_time_constant_param()

    def __post_init__(self) -> None:
        validate(self, 'MotionPidParams')
        if self.i_clamp_min > self.i_clamp_max:
            msg = (f'MotionPidParams: i_clamp_min = {self.i_clamp_min:g} V is above i_clamp_max = '
                   f'{self.i_clamp_max:g} V.')
            raise ParameterError(msg)
        if self.u_clamp_min >= self.u_clamp_max:
            msg = (f'MotionPidParams: u_clamp_min = {self.u_clamp_min:g} V must be below u_clamp_max = '
                   f'{self.u_clamp_max:g} V.')
            raise ParameterError(msg)
        if self.antiwindup_strategy not in ANTIWINDUP_STRATEGIES:
            msg = (f'MotionPidParams: antiwindup_strategy {self.antiwindup_strategy!r} is not one of '
                   f'{", ".join(ANTIWINDUP_STRATEGIES)}.')
            raise ParameterError(msg)


(K_P, K_I, K_D, K_A, K_FV, K_FA, K_FC, K_VT, K_FILTER_W, K_DB, K_DBS, K_I_MAX, K_I_MIN, K_U_MAX, K_U_MIN, K_BIAS,
 K_STRATEGY, K_TRACKING, K_PLAY, K_REVERSAL, K_DECISION, K_NOISE_RATIO, K_NOISE_W, K_FS, K_FRICTION_LEAD,
 K_STRIBECK) = (motion_common.N_COMMON_CONSTANTS + i for i in range(26))
N_CONSTANTS = motion_common.N_COMMON_CONSTANTS + 26
X_INTEGRAL, X_DE, X_DDE, X_SPOOL, X_SIDE, X_DECIDED, X_NOISE = (motion_common.N_COMMON_STATE + i for i in range(7))
N_STATE = motion_common.N_COMMON_STATE + 7
O_VOLTAGE, O_SATURATED, O_ERROR, O_P, O_I, O_D, O_A, O_FF, O_COMPLETE, O_CLAMPED = range(10)
N_OUTPUT = 10


def constants(params: MotionPidParams, period_s: float, limits_m: tuple[float, float]) -> np.ndarray:
    """Gains and limits packed for :func:`motion_pid_step`."""
    c = np.zeros(N_CONSTANTS)
    c[:motion_common.N_COMMON_CONSTANTS] = motion_common.common_constants(
        limits_m, params.complete_band_m, params.complete_time_s, period_s, params.rest_dead_zone_m,
        params.rest_friction_band_m)
    c[K_P], c[K_I], c[K_D], c[K_A] = params.p_v_per_mm, params.i_v_per_mm_s, params.d_v_s_per_mm, params.a_v_s2_per_mm
    c[K_FV], c[K_FA], c[K_FC] = (params.velocity_feedforward_v_s_per_m, params.acceleration_feedforward_v_s2_per_m,
                                 params.friction_feedforward_v)
    c[K_VT] = params.friction_smoothing_m_per_s
    c[K_FS], c[K_FRICTION_LEAD] = params.static_feedforward_v, params.friction_lead_s
    c[K_STRIBECK] = params.stribeck_velocity_m_per_s
    c[K_FILTER_W] = low_pass.weight(params.derivative_filter_time_constant_s, period_s)
    c[K_DB], c[K_DBS] = params.dead_band_v, params.dead_band_smoothing_v
    c[K_I_MAX], c[K_I_MIN], c[K_U_MAX], c[K_U_MIN] = params.i_clamp_max, params.i_clamp_min, params.u_clamp_max, \
        params.u_clamp_min
    c[K_BIAS] = params.u_bias_v
    c[K_STRATEGY] = float(ANTIWINDUP_STRATEGIES.index(params.antiwindup_strategy))
    c[K_TRACKING] = params.tracking_time_constant
    c[K_PLAY], c[K_REVERSAL] = params.valve_hysteresis_v, params.valve_play_reversal_v
    c[K_DECISION] = low_pass.weight(params.valve_play_decision_time_constant_s, period_s)
    c[K_NOISE_RATIO] = params.valve_play_reversal_noise_ratio
    c[K_NOISE_W] = low_pass.weight(params.valve_play_noise_time_constant_s, period_s)
    return c


def initial_state(params: MotionPidParams) -> np.ndarray:
    """No integral, the filters unset, the spool at the closed centre on the play's upper side."""
    x = np.zeros(N_STATE)
    x[:motion_common.N_COMMON_STATE] = motion_common.initial_common_state()
    x[X_DE] = x[X_DDE] = math.nan
    x[X_SPOOL] = x[X_DECIDED] = params.u_bias_v
    x[X_SIDE] = 1.0
    return x


@njit(cache=True, error_model='numpy')
def motion_pid_step(c: np.ndarray, x: np.ndarray, inp: np.ndarray, out: np.ndarray) -> None:
    """One period (module docstring) into ``out``; integral, filters and the play's model in ``x`` in place."""
    t = c[motion_common.K_PERIOD]
    x_d, v_d, a_d, _, clamped = motion_common.reference(c, x, inp)
    e = (x_d - inp[pi.X]) * 1000.0  # mm
    de, dde = (v_d - inp[pi.V]) * 1000.0, (a_d - inp[pi.A]) * 1000.0
    if not (math.isfinite(e) and math.isfinite(de) and math.isfinite(dde)):
        out[O_VOLTAGE], out[O_SATURATED], out[O_ERROR] = c[K_BIAS], 1.0, math.nan
        out[O_P] = out[O_D] = out[O_A] = out[O_FF] = 0.0
        out[O_I], out[O_COMPLETE], out[O_CLAMPED] = x[X_INTEGRAL], 0.0, 1.0 if clamped else 0.0
        x[X_SPOOL] = backlash.spool_after(x[X_SPOOL], c[K_BIAS], c[K_PLAY])
        return
    # the derivatives' errors low-passed once more: e_f += w (e - e_f)
    w = c[K_FILTER_W]
    if math.isnan(x[X_DE]):
        x[X_DE], x[X_DDE] = de, dde
    x[X_DE] += w * (de - x[X_DE])
    x[X_DDE] += w * (dde - x[X_DDE])
    p_term, d_term, a_term = c[K_P] * e, c[K_D] * x[X_DE], c[K_A] * x[X_DDE]
    # feed-forward: F_v v_d + F_a a_d + (F_c + F_s e^-(v/v_s)^2) tanh((v_d + tau_f a_d) / v_t)
    rest = math.exp(-(inp[pi.V] / c[K_STRIBECK]) ** 2)
    sign, _ = motion_common.friction_sign(c, -e / 1000.0, v_d, a_d, c[K_FRICTION_LEAD], c[K_VT])
    ff = c[K_FV] * v_d + c[K_FA] * a_d + (c[K_FC] + c[K_FS] * rest) * sign
    unsat = c[K_BIAS] + p_term + d_term + a_term + x[X_INTEGRAL] + ff
    # the dead band jumped about the bias: u + d tanh((u - u_bias)/d_s)
    if c[K_DB] > 0.0:
        unsat += c[K_DB] * math.tanh((unsat - c[K_BIAS]) / c[K_DBS])
    u = min(max(unsat, c[K_U_MIN]), c[K_U_MAX])
    saturated = u != unsat
    strategy = c[K_STRATEGY]
    if not motion_common.integrating(c, e / 1000.0, v_d, a_d):
        pass  # within the dead zone at rest: the integral holds
    elif strategy == 1.0:  # back_calculation
        x[X_INTEGRAL] += t * (c[K_I] * e + (u - unsat) / c[K_TRACKING])
    elif strategy == 2.0:  # conditional_integration
        if not saturated or (unsat > u and e < 0) or (unsat < u and e > 0):
            x[X_INTEGRAL] += t * c[K_I] * e
    else:
        x[X_INTEGRAL] += t * c[K_I] * e
    x[X_INTEGRAL] = min(max(x[X_INTEGRAL], c[K_I_MIN]), c[K_I_MAX])
    command, x[X_SIDE], x[X_DECIDED], x[X_NOISE] = backlash.inverse(
        x[X_SPOOL], x[X_SIDE], x[X_DECIDED], x[X_NOISE], u, c[K_PLAY], c[K_REVERSAL], c[K_DECISION],
        c[K_NOISE_RATIO], c[K_NOISE_W])
    x[X_SPOOL] = backlash.spool_after(x[X_SPOOL], command, c[K_PLAY])
    out[O_VOLTAGE], out[O_SATURATED], out[O_ERROR] = command, 1.0 if saturated else 0.0, -e / 1000.0
    out[O_P], out[O_I], out[O_D], out[O_A], out[O_FF] = p_term, x[X_INTEGRAL], d_term, a_term, ff
    out[O_COMPLETE] = 1.0 if motion_common.complete(c, x, -e / 1000.0, v_d, a_d) else 0.0
    out[O_CLAMPED] = 1.0 if clamped else 0.0


class MotionPidController:
    """The motion state controller at a fixed period (module docstring; the step is :func:`motion_pid_step`)."""

    def __init__(self, params: MotionPidParams, period_s: float, limits_m: tuple[float, float]) -> None:
        self.period_s, self.limits_m = period_s, limits_m
        self.state = initial_state(params)
        self.set_params(params)

    def set_params(self, params: MotionPidParams) -> None:
        """New gains from the next step on; the integral is kept within the new clamps."""
        self.params = params
        self.constants = constants(params, self.period_s, self.limits_m)
        self.state[X_INTEGRAL] = min(max(self.state[X_INTEGRAL], params.i_clamp_min), params.i_clamp_max)

    def lead_step(self, step: int, period_s: float, last_step: int) -> int:
        """The motion PID reads no pressure reference ahead."""
        return step

    def step(self, inp: np.ndarray) -> np.ndarray:
        """One period's outputs (the ``O_*`` slots) for its inputs (:mod:`~pneumatic_arc.control.period_inputs`)."""
        out = np.full(N_OUTPUT, math.nan)
        motion_pid_step(self.constants, self.state, inp, out)
        return out

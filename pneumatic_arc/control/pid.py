"""PID comparator for chamber B pressure, with what a good PID has.

u = u_bias + P + I + D, clamped to [u_clamp_min, u_clamp_max] (within 0..10 V), with

- P = p e, e = p_bd - p_b in kPa (gains are per kPa so they read as ordinary numbers);
- D = d * de_f/dt, the derivative of the error after a first-order low-pass of time constant
  ``derivative_filter_time_constant_s`` (exact discretisation), so noise is not amplified;
- I = integral of i psi(e), clamped to [i_clamp_min, i_clamp_max], psi(e) = e scheduled to a
  fraction ``i_small_error_ratio`` inside ``i_error_scale_pa`` (:mod:`pneumatic_arc.control.error_schedule`,
  as ARC's d_p0_hat; 1 is the textbook integral of e), with anti-windup:
  ``back_calculation`` (dI/dt = i e + (u_sat - u)/T_t) or ``conditional_integration``
  (integrate only while unsaturated or while the error drives out of saturation), or ``none``;
- the command sent is the inverse of the spool's play (``valve_hysteresis_v``, measured on the
  flow bench; :mod:`pneumatic_arc.control.backlash`, 0 sends u unchanged), as for ARC.

Parameter names follow ros2_control's control_toolbox PID where it has one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from plant_sim.param_spec import ParameterError, param, validate
from pneumatic_arc.control import backlash, error_schedule, low_pass

ANTIWINDUP_STRATEGIES = ('none', 'back_calculation', 'conditional_integration')


@dataclass(frozen=True)
class PidParams:
    """Gains and limits of the PID comparator."""

    p: float = param(0.05, unit='V/kPa', lo=0.0, hi=1e3, doc='proportional gain')
    i: float = param(0.5, unit='V/(kPa s)', lo=0.0, hi=1e5, doc='integral gain')
    i_small_error_ratio: float = error_schedule.ratio_param('I')
    i_error_scale_pa: float = error_schedule.scale_param('I')
    d: float = param(0.0005, unit='V s/kPa', lo=0.0, hi=1e2, doc='derivative gain')
    derivative_filter_time_constant_s: float = param(0.005, unit='s', lo=1e-5, hi=10.0,
                                                     doc='low-pass on the error before differentiation')
    i_clamp_max: float = param(5.0, unit='V', lo=-10.0, hi=10.0, doc='upper limit of the integral term')
    i_clamp_min: float = param(-5.0, unit='V', lo=-10.0, hi=10.0, doc='lower limit of the integral term')
    u_clamp_max: float = param(10.0, unit='V', lo=0.0, hi=10.0, doc='upper output limit')
    u_clamp_min: float = param(0.0, unit='V', lo=0.0, hi=10.0, doc='lower output limit')
    u_bias_v: float = param(5.0, unit='V', lo=0.0, hi=10.0, doc='output at zero error (the closed centre)')
    antiwindup_strategy: str = param('back_calculation', unit='',
                                     doc='none | back_calculation | conditional_integration')
    tracking_time_constant: float = param(0.05, unit='s', lo=1e-5, hi=100.0, lo_open=True,
                                          doc='T_t of back-calculation')
    use_estimate: bool = param(True, unit='', doc='act on the Kalman estimate (true) or the raw pressure')
    valve_hysteresis_v: float = backlash.width_param()
    valve_play_reversal_v: float = backlash.reversal_param()
    valve_play_decision_time_constant_s: float = backlash.decision_param()
    valve_play_reversal_noise_ratio: float = backlash.noise_ratio_param()
    valve_play_noise_time_constant_s: float = backlash.noise_time_constant_param()

    def __post_init__(self) -> None:
        validate(self, 'PidParams')
        if self.i_clamp_min > self.i_clamp_max:
            msg = f'PidParams: i_clamp_min = {self.i_clamp_min:g} V is above i_clamp_max = {self.i_clamp_max:g} V.'
            raise ParameterError(msg)
        if self.u_clamp_min >= self.u_clamp_max:
            msg = f'PidParams: u_clamp_min = {self.u_clamp_min:g} V must be below u_clamp_max = {self.u_clamp_max:g} V.'
            raise ParameterError(msg)
        if self.antiwindup_strategy not in ANTIWINDUP_STRATEGIES:
            msg = (f'PidParams: antiwindup_strategy {self.antiwindup_strategy!r} is not one of '
                   f'{", ".join(ANTIWINDUP_STRATEGIES)}.')
            raise ParameterError(msg)


@dataclass(frozen=True)
class PidOutput:
    """One PID step's terms [V] and the command."""

    voltage_v: float
    saturated: bool
    error_pa: float
    p_term_v: float
    i_term_v: float
    d_term_v: float


# --- the compiled step: packed constants and state -----------------------------------------
(P_P, P_I, P_D, P_FILTER_W, P_I_MAX, P_I_MIN, P_U_MAX, P_U_MIN, P_BIAS, P_STRATEGY, P_TRACKING,
 P_PERIOD, P_PLAY, P_REVERSAL, P_RATIO, P_SCALE, P_DECISION, P_NOISE_RATIO, P_NOISE_W, P_USE_ESTIMATE) = range(20)
N_CONSTANTS = 20
"""P_USE_ESTIMATE: the pressure the step acts on is the Kalman estimate (1) or the raw reading (0);
the caller chooses which it hands :func:`pid_step` (the registry's step reads it)."""
X_INTEGRAL, X_FILTERED, X_SPOOL, X_SIDE, X_DECIDED, X_NOISE = range(6)
"""X_SPOOL: where the spool is (the last command behind the model of its play), X_SIDE the side
of the play the command sits on, X_DECIDED the low-passed voltage the side is decided on, X_NOISE
its mean change a period (the reversal's noise part)."""
N_STATE = 6
O_VOLTAGE, O_SATURATED, O_ERROR, O_P, O_I, O_D = range(6)
N_OUTPUT = 6


def constants(params: PidParams, period_s: float) -> np.ndarray:
    """Gains and limits packed for :func:`pid_step`; the derivative filter's weight w = 1 - exp(-T/tau)."""
    c = np.empty(N_CONSTANTS)
    c[P_P], c[P_I], c[P_D] = params.p, params.i, params.d
    c[P_FILTER_W] = low_pass.weight(params.derivative_filter_time_constant_s, period_s)
    c[P_I_MAX], c[P_I_MIN] = params.i_clamp_max, params.i_clamp_min
    c[P_U_MAX], c[P_U_MIN], c[P_BIAS] = params.u_clamp_max, params.u_clamp_min, params.u_bias_v
    c[P_STRATEGY] = float(ANTIWINDUP_STRATEGIES.index(params.antiwindup_strategy))
    c[P_TRACKING], c[P_PERIOD] = params.tracking_time_constant, period_s
    c[P_PLAY], c[P_REVERSAL] = params.valve_hysteresis_v, params.valve_play_reversal_v
    c[P_DECISION] = low_pass.weight(params.valve_play_decision_time_constant_s, period_s)
    c[P_NOISE_RATIO] = params.valve_play_reversal_noise_ratio
    c[P_NOISE_W] = low_pass.weight(params.valve_play_noise_time_constant_s, period_s)
    c[P_RATIO], c[P_SCALE] = params.i_small_error_ratio, params.i_error_scale_pa / 1000.0  # kPa, as e
    c[P_USE_ESTIMATE] = float(params.use_estimate)
    return c


@njit(cache=True, error_model='numpy')
def pid_step(c: np.ndarray, x: np.ndarray, pressure_pa: float, desired_pa: float, out: np.ndarray) -> None:
    """One control period (module docstring) into ``out``; integral and filter in ``x`` in place."""
    t = c[P_PERIOD]
    e = (desired_pa - pressure_pa) / 1000.0  # kPa
    if not math.isfinite(e):  # a non-finite input, or two finite ones whose difference overflows
        out[O_VOLTAGE], out[O_SATURATED], out[O_ERROR] = c[P_BIAS], 1.0, math.nan
        out[O_P], out[O_I], out[O_D] = 0.0, x[X_INTEGRAL], 0.0
        x[X_SPOOL] = backlash.spool_after(x[X_SPOOL], c[P_BIAS], c[P_PLAY])
        return
    # D: derivative of the low-passed error, e_f += w (e - e_f), w = 1 - exp(-T/tau)
    if math.isnan(x[X_FILTERED]):
        x[X_FILTERED] = e
    previous = x[X_FILTERED]
    x[X_FILTERED] += c[P_FILTER_W] * (e - x[X_FILTERED])
    d_term = c[P_D] * (x[X_FILTERED] - previous) / t
    p_term = c[P_P] * e
    unsat = c[P_BIAS] + p_term + x[X_INTEGRAL] + d_term
    u = min(max(unsat, c[P_U_MIN]), c[P_U_MAX])
    saturated = u != unsat
    # I with anti-windup, then clamped; it integrates psi(e), scheduled on the error
    # (control/error_schedule.py; psi(e) = e where i_small_error_ratio = 1, the textbook integrator)
    integrand = c[P_I] * error_schedule.scheduled(e, c[P_RATIO], c[P_SCALE])
    strategy = c[P_STRATEGY]
    if strategy == 1.0:  # back_calculation
        x[X_INTEGRAL] += t * (integrand + (u - unsat) / c[P_TRACKING])
    elif strategy == 2.0:  # conditional_integration
        if not saturated or (unsat > u and e < 0) or (unsat < u and e > 0):
            x[X_INTEGRAL] += t * integrand
    else:
        x[X_INTEGRAL] += t * integrand
    x[X_INTEGRAL] = min(max(x[X_INTEGRAL], c[P_I_MIN]), c[P_I_MAX])
    command, x[X_SIDE], x[X_DECIDED], x[X_NOISE] = backlash.inverse(
        x[X_SPOOL], x[X_SIDE], x[X_DECIDED], x[X_NOISE], u, c[P_PLAY], c[P_REVERSAL], c[P_DECISION],
        c[P_NOISE_RATIO], c[P_NOISE_W])
    x[X_SPOOL] = backlash.spool_after(x[X_SPOOL], command, c[P_PLAY])
    out[O_VOLTAGE], out[O_SATURATED], out[O_ERROR] = command, 1.0 if saturated else 0.0, e * 1000.0
    out[O_P], out[O_I], out[O_D] = p_term, x[X_INTEGRAL], d_term


class PidController:
    """Discrete PID at a fixed period (module docstring; the step is :func:`pid_step`)."""

    def __init__(self, params: PidParams, period_s: float) -> None:
        self.period_s = period_s
        # integral [V], low-passed error [kPa] (set at the first step), the spool at the closed centre [V],
        # the command on the play's upper side, the decision's low-pass at the centre [V], no noise seen yet
        self.state = np.array([0.0, math.nan, 5.0, 1.0, 5.0, 0.0])
        self._out = np.zeros(N_OUTPUT)
        self.set_params(params)

    def set_params(self, params: PidParams) -> None:
        """New gains from the next step on; the integral is kept within the new clamps."""
        self.params = params
        self.constants = constants(params, self.period_s)
        self.state[X_INTEGRAL] = min(max(self.state[X_INTEGRAL], params.i_clamp_min), params.i_clamp_max)

    def lead_step(self, step: int, period_s: float, last_step: int) -> int:
        """The PID reads no reference ahead."""
        return step

    @property
    def integral_v(self) -> float:
        """The integral term [V]."""
        return float(self.state[X_INTEGRAL])

    def step(self, pressure_pa: float, desired_pa: float) -> PidOutput:
        """One control period."""
        out = self._out
        pid_step(self.constants, self.state, float(pressure_pa), float(desired_pa), out)
        v = out.tolist()
        return PidOutput(v[O_VOLTAGE], v[O_SATURATED] > 0.5, v[O_ERROR], v[O_P], v[O_I], v[O_D])

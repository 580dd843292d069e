"""PID comparator for chamber B pressure, with what a good PID has.

u = u_bias + P + I + D, clamped to [u_clamp_min, u_clamp_max] (within 0..10 V), with

- P = p e, e = p_bd - p_b in kPa (gains are per kPa so they read as ordinary numbers);
- D = d * de_f/dt, the derivative of the error after a first-order low-pass of time constant
  ``derivative_filter_time_constant_s`` (exact discretisation), so noise is not amplified;
- I = integral of i e, clamped to [i_clamp_min, i_clamp_max], with anti-windup:
  ``back_calculation`` (dI/dt = i e + (u_sat - u)/T_t) or ``conditional_integration``
  (integrate only while unsaturated or while the error drives out of saturation), or ``none``.

Parameter names follow ros2_control's control_toolbox PID where it has one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from plant_sim.param_spec import ParameterError, param, validate

ANTIWINDUP_STRATEGIES = ('none', 'back_calculation', 'conditional_integration')


@dataclass(frozen=True)
class PidParams:
    """Gains and limits of the PID comparator."""

    p: float = param(0.05, unit='V/kPa', lo=0.0, hi=1e3, doc='proportional gain')
    i: float = param(0.5, unit='V/(kPa s)', lo=0.0, hi=1e5, doc='integral gain')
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


class PidController:
    """Discrete PID at a fixed period (see module docstring)."""

    def __init__(self, params: PidParams, period_s: float) -> None:
        self.params = params
        self.period_s = period_s
        self.integral_v = 0.0
        self._filtered_error = math.nan
        self._last_voltage = params.u_bias_v

    def set_params(self, params: PidParams) -> None:
        """New gains from the next step on; the integral is kept within the new clamps."""
        self.params = params
        self.integral_v = min(max(self.integral_v, params.i_clamp_min), params.i_clamp_max)

    def step(self, pressure_pa: float, desired_pa: float) -> PidOutput:
        """One control period."""
        prm, t = self.params, self.period_s
        if not (math.isfinite(pressure_pa) and math.isfinite(desired_pa)):
            return PidOutput(prm.u_bias_v, True, math.nan, 0.0, self.integral_v, 0.0)
        e = (desired_pa - pressure_pa) / 1000.0  # kPa
        # D: derivative of the low-passed error, e_f += w (e - e_f), w = 1 - exp(-T/tau)
        if math.isnan(self._filtered_error):
            self._filtered_error = e
        w = 1.0 - math.exp(-t / prm.derivative_filter_time_constant_s)
        previous = self._filtered_error
        self._filtered_error += w * (e - self._filtered_error)
        d_term = prm.d * (self._filtered_error - previous) / t
        p_term = prm.p * e
        unsat = prm.u_bias_v + p_term + self.integral_v + d_term
        u = min(max(unsat, prm.u_clamp_min), prm.u_clamp_max)
        saturated = u != unsat
        # I with anti-windup, then clamped
        if prm.antiwindup_strategy == 'back_calculation':
            self.integral_v += t * (prm.i * e + (u - unsat) / prm.tracking_time_constant)
        elif prm.antiwindup_strategy == 'conditional_integration':
            if not saturated or (unsat > u and e < 0) or (unsat < u and e > 0):
                self.integral_v += t * prm.i * e
        else:
            self.integral_v += t * prm.i * e
        self.integral_v = min(max(self.integral_v, prm.i_clamp_min), prm.i_clamp_max)
        self._last_voltage = u
        return PidOutput(u, saturated, e * 1000.0, p_term, self.integral_v, d_term)

"""What valve A's closed-loop controllers share: the reference they track and "motion complete".

- The reference of a period is the motion reference's x_d, v_d, a_d, jerk (:mod:`pneumatic_arc.control.period_inputs`),
  clamped to the software end positions [x_min, x_max]: an x_d past one is held at it, with its
  derivatives zero, and the period is flagged (the nodes say so with a WARN). Where the scenario has
  no motion (x_d NaN) the controller holds the position it first saw.
- Motion complete (as industrial positioning controllers have it, "MC"): the reference is at rest
  (v_d = a_d = 0) and the estimated position has stayed within ``complete_band_m`` of it for
  ``complete_time_s``; it is cleared as soon as either stops holding.
- The friction's direction, for both controllers' compensation: the sign of the reference's velocity
  led by tau_f, tanh((v_d + tau_f a_d) / v_t), while the reference moves; at rest, the direction
  toward the target, tanh(-e / e_r) (``rest_friction_band_m`` e_r; 0: none at rest), so the
  compensation breaks the carriage loose toward its target and fades inside e_r
  (:func:`friction_sign`).
- At rest, the integrating parts (the ARC's estimates, the PID's integral) stop where the error
  is within ``rest_dead_zone_m``: static friction holds the carriage there, and integrating a
  small error against it only builds a force that breaks it loose past the target (stick-slip
  hunting). :func:`integrating` says when they integrate.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit

from plant_sim.param_spec import param
from pneumatic_arc.control import period_inputs as pi

# slots of the shared part of a motion controller's state
M_HOLD, M_TIMER, M_COMPLETE = 0, 1, 2
N_COMMON_STATE = 3
# slots of the shared part of its constants
K_X_MIN, K_X_MAX, K_BAND, K_COMPLETE_TIME, K_PERIOD, K_DEAD_ZONE, K_REST_BAND = 0, 1, 2, 3, 4, 5, 6
N_COMMON_CONSTANTS = 7


def band_param() -> Any:
    """``complete_band_m``: one definition for both controllers."""
    return param(20e-6, unit='m', lo=0.0, lo_open=True, hi=0.1,
                 doc='motion complete: the estimated position stays within this of the reference at rest')


def time_param() -> Any:
    """``complete_time_s``: one definition for both controllers."""
    return param(0.05, unit='s', lo=0.0, hi=10.0,
                 doc='motion complete: the position has stayed within complete_band_m for this long')


def dead_zone_param() -> Any:
    """``rest_dead_zone_m``: one definition for both controllers."""
    return param(0.0, unit='m', lo=0.0, hi=0.01,
                 doc='at rest, errors within this are not integrated (0: always integrated)')


def rest_band_param() -> Any:
    """``rest_friction_band_m``: one definition for both controllers."""
    return param(0.0, unit='m', lo=0.0, hi=0.01,
                 doc='at rest the friction is compensated toward the target, tanh(-e / this) (0: not at rest)')


def common_constants(limits_m: tuple[float, float], band_m: float, complete_time_s: float,
                     period_s: float, dead_zone_m: float, rest_band_m: float) -> np.ndarray:
    """The shared constants: the software end positions, the completion band and time, the period,
    the dead zone at rest, the friction's band at rest."""
    return np.array([limits_m[0], limits_m[1], band_m, complete_time_s, period_s, dead_zone_m, rest_band_m])


def initial_common_state() -> np.ndarray:
    """No hold position yet, no time in the band, not complete."""
    x = np.zeros(N_COMMON_STATE)
    x[M_HOLD] = math.nan
    return x


@njit(cache=True, error_model='numpy')
def reference(c: np.ndarray, x: np.ndarray, inp: np.ndarray) -> tuple[float, float, float, float, bool]:
    """(x_d, v_d, a_d, jerk, clamped) of the period (module docstring); ``x`` the shared state."""
    x_d, v_d, a_d, j_d = inp[pi.X_D], inp[pi.V_D], inp[pi.A_D], inp[pi.J_D]
    if math.isnan(x[M_HOLD]):
        x[M_HOLD] = inp[pi.X] if math.isfinite(inp[pi.X]) else inp[pi.X_M]
    if not math.isfinite(x_d):
        return x[M_HOLD], 0.0, 0.0, 0.0, False
    if x_d < c[K_X_MIN] or x_d > c[K_X_MAX]:
        return min(max(x_d, c[K_X_MIN]), c[K_X_MAX]), 0.0, 0.0, 0.0, True
    return x_d, v_d, a_d, j_d, False


@njit(cache=True, error_model='numpy')
def complete(c: np.ndarray, x: np.ndarray, error_m: float, v_d: float, a_d: float) -> bool:
    """Motion complete after this period (module docstring); advances the shared state ``x``."""
    if v_d == 0.0 and a_d == 0.0 and abs(error_m) <= c[K_BAND]:
        x[M_TIMER] += c[K_PERIOD]
    else:
        x[M_TIMER] = 0.0
    done = x[M_TIMER] >= c[K_COMPLETE_TIME] - 1e-12
    x[M_COMPLETE] = 1.0 if done else 0.0
    return done


@njit(cache=True, error_model='numpy')
def integrating(c: np.ndarray, error_m: float, v_d: float, a_d: float) -> bool:
    """The integrating parts integrate this period: the reference moves, or the error is outside the
    dead zone (module docstring)."""
    return not (v_d == 0.0 and a_d == 0.0 and abs(error_m) <= c[K_DEAD_ZONE])


@njit(cache=True, error_model='numpy')
def friction_sign(c: np.ndarray, error_m: float, v_d: float, a_d: float, lead_s: float, smoothing_m_per_s: float,
                  ) -> tuple[float, float]:
    """(the friction's direction S, its rate S' per unit of v_f' while moving) of the module docstring."""
    if v_d == 0.0 and a_d == 0.0:
        band = c[K_REST_BAND]
        return (math.tanh(-error_m / band) if band > 0.0 else 0.0), 0.0
    sign = math.tanh((v_d + lead_s * a_d) / smoothing_m_per_s)
    return sign, (1.0 - sign * sign) / smoothing_m_per_s

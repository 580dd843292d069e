"""Carriage of the rodless cylinder: Karnopp stick-slip with Stribeck friction, and end stops.

Sliding friction: F_f = sign(v) (F_c + (F_s - F_c) exp(-(v/v_s)^2)) + b v. Inside the stick band
|v| < v_stick the carriage sticks while the driving force stays below F_s (its velocity is
brought to zero with time constant STICK_TIME_CONSTANT_S), and breaks away with F_s once the
force exceeds it. End stops are stiff spring-dampers that only push.
"""

from __future__ import annotations

import math

from numba import njit

STICK_TIME_CONSTANT_S = 2e-4
STRIBECK_GONE = 50.0
"""(v / v_s)^2 beyond which exp(-(v/v_s)^2) is not computed (module docstring)."""


@njit(cache=True, error_model='numpy', inline='always')
def end_stop_force(position_m: float, velocity_m_s: float, stroke_m: float, stiffness: float,
                   damping: float) -> float:
    """Force [N] of the end stops at x < 0 and x > stroke (push only)."""
    if position_m < 0.0:
        return max(0.0, -stiffness * position_m - damping * velocity_m_s)
    if position_m > stroke_m:
        return min(0.0, -stiffness * (position_m - stroke_m) - damping * velocity_m_s)
    return 0.0


@njit(cache=True, error_model='numpy', inline='always')
def acceleration(velocity_m_s: float, driving_force_n: float, mass_kg: float, coulomb_n: float,
                 static_n: float, stribeck_velocity: float, viscous: float, stick_velocity: float,
                 friction_enabled: bool) -> float:
    """Carriage acceleration [m/s^2] under the driving force and friction."""
    v = velocity_m_s
    if not friction_enabled:
        return (driving_force_n - viscous * v) / mass_kg
    if abs(v) < stick_velocity:
        if abs(driving_force_n) <= static_n:
            return -v / STICK_TIME_CONSTANT_S
        return (driving_force_n - math.copysign(static_n, driving_force_n)) / mass_kg
    ratio_sq = (v / stribeck_velocity) ** 2
    # beyond ratio^2 = 50 the Stribeck hump (e^-50 = 2e-22 of it) is below the rounding of F_c
    stribeck = coulomb_n if ratio_sq > STRIBECK_GONE else coulomb_n + (static_n - coulomb_n) * math.exp(-ratio_sq)
    friction = math.copysign(stribeck, v) + viscous * v
    return (driving_force_n - friction) / mass_kg

"""The cylinder's pneumatic stiffness, and chamber B's pressure that sets it (the seed's "motion and stiffness").

A rodless cylinder with both chambers closed resists a small displacement dx like a spring: each
chamber's gas is compressed polytropically (p V^n constant), so dp_a = -n p_a A dx / V_a and
dp_b = +n p_b A dx / V_b, and the force A (p_a - p_b) changes by

.. math::

    k = -\\frac{dF}{dx} = n A^2 \\left(\\frac{p_a}{V_a} + \\frac{p_b}{V_b}\\right),
    \\qquad V_a = V_0 + A x,\\quad V_b = V_0 + A (L - x)

(the stiffness of pneumatic servo drives, e.g. Richer & Hurmuzlu 2000; n between 1, isothermal,
and the heat capacity ratio, adiabatic: the controller's model takes its a = 1.2 of Eq. 1). The
motion controller sets the difference p_a - p_b (the force the carriage needs); the sum, and so
the stiffness, is free. Chamber B's controller sets it: for the difference d = p_a - p_b the
cylinder holds now, k = n A^2 ((p_b + d)/V_a + p_b/V_b) is k_d where

.. math::

    p_{bd} = \\frac{N}{G},\\quad N = \\frac{k_d}{n A^2} - \\frac{d}{V_a},\\quad G = \\frac{1}{V_a} + \\frac{1}{V_b},
    \\qquad \\dot p_{bd} = \\frac{\\dot N G - N \\dot G}{G^2},\\quad
    \\dot N = \\frac{\\dot k_d}{n A^2} - \\frac{\\dot d}{V_a} + \\frac{d A \\dot x}{V_a^2},\\quad
    \\dot G = A \\dot x \\left(\\frac{1}{V_b^2} - \\frac{1}{V_a^2}\\right),

with the carriage's position and velocity as the estimator has them and d low-passed with the
time constant tau_d (``difference_time_constant_s`` of the scenario's reference), its rate that of
the low-passed d (:func:`filtered_difference`). Written with d rather than p_a, the reference does
not chase the pressure the motion controller raises with it: the motion controller holds d (the
force), and p_bd moves only with k_d and the volumes (a reference that took p_a itself would move
by -V_b/V_a for each pascal the force loop adds to chamber A, a loop gain past one wherever
V_b > V_a). d holds chamber B's own estimate too, by V_b/(V_a + V_b) < 1 of a pascal for each of
its own; the low-pass keeps that, and the estimates' noise, out of the reference's rate, which
chamber B's model compensation takes. p_bd is held within what chamber B
can reach (half the ambient pressure to the supply), its rate zero where it is held.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from pneumatic_arc.control.chamber_model import C_AREA, C_STROKE, C_V0


@njit(cache=True, error_model='numpy')
def stiffness_n_per_m(index: float, area_m2: float, dead_volume_m3: float, stroke_m: float, pressure_a_pa: float,
                      pressure_b_pa: float, position_m: float) -> float:
    """k = n A^2 (p_a / V_a + p_b / V_b) [N/m] (module docstring)."""
    x = max(0.0, min(stroke_m, position_m))
    v_a = dead_volume_m3 + area_m2 * x
    v_b = dead_volume_m3 + area_m2 * (stroke_m - x)
    return index * area_m2 * area_m2 * (pressure_a_pa / v_a + pressure_b_pa / v_b)


@njit(cache=True, error_model='numpy')
def pressure_for_stiffness(index: float, area_m2: float, dead_volume_m3: float, stroke_m: float, stiffness: float,
                           stiffness_rate: float, difference_pa: float, difference_rate: float, position_m: float,
                           velocity_m_per_s: float, lowest_pa: float, highest_pa: float) -> tuple[float, float]:
    """(p_bd [Pa], dp_bd/dt [Pa/s]) that give the stiffness k_d with its rate for the pressure
    difference d = p_a - p_b and its rate (module docstring)."""
    x = max(0.0, min(stroke_m, position_m))
    v_a = dead_volume_m3 + area_m2 * x
    v_b = dead_volume_m3 + area_m2 * (stroke_m - x)
    na2 = index * area_m2 * area_m2
    numerator = stiffness / na2 - difference_pa / v_a
    g = 1.0 / v_a + 1.0 / v_b
    p_bd = numerator / g
    dv = area_m2 * velocity_m_per_s
    numerator_rate = stiffness_rate / na2 - difference_rate / v_a + difference_pa * dv / (v_a * v_a)
    g_rate = dv * (1.0 / (v_b * v_b) - 1.0 / (v_a * v_a))
    rate = (numerator_rate * g - numerator * g_rate) / (g * g)
    if not (p_bd >= lowest_pa and p_bd <= highest_pa) or not math.isfinite(rate):
        return min(max(p_bd, lowest_pa), highest_pa), 0.0
    return p_bd, rate


@njit(cache=True, error_model='numpy')
def stiffness_reference(index: float, model: np.ndarray, stiffness: float, stiffness_rate: float,
                        difference_pa: float, difference_rate: float, position_m: float, velocity_m_per_s: float,
                        lowest_pa: float, highest_pa: float) -> tuple[float, float]:
    """:func:`pressure_for_stiffness` with the chamber's geometry from the controller's model constants
    (:func:`~pneumatic_arc.control.chamber_model.model_constants`)."""
    return pressure_for_stiffness(index, model[C_AREA], model[C_V0], model[C_STROKE], stiffness, stiffness_rate,
                                  difference_pa, difference_rate, position_m, velocity_m_per_s, lowest_pa, highest_pa)


@njit(cache=True, error_model='numpy')
def filtered_difference(state: np.ndarray, difference_pa: float, weight: float, period_s: float) -> tuple[float, float]:
    """(d_f [Pa], its rate [Pa/s]): d low-passed, d_f += w (d - d_f), its change over the period; ``state[0]``
    holds d_f (NaN before the first period, which starts it at d)."""
    if math.isnan(state[0]):
        state[0] = difference_pa
    previous = state[0]
    state[0] += weight * (difference_pa - previous)
    return state[0], (state[0] - previous) / period_s

"""Ideal-gas flow through a restriction: the plant's *true* law (ISO 6358 with a laminar tail).

The controller's model of the same flow (seed Eq. 2-4) lives in
:mod:`pneumatic_arc.control.flow_model`; the two are kept apart on purpose.

.. math::

    q = C_d(p_r)\\,A\\,C_{ch}\\,\\frac{p_{up}}{\\sqrt{T_{up}}}\\,\\psi(p_r),\\qquad
    \\psi = \\begin{cases} 1 & p_r \\le b \\\\
    \\sqrt{1-\\left(\\frac{p_r-b}{1-b}\\right)^2} & b < p_r \\le \\lambda \\\\
    \\psi(\\lambda)\\,\\frac{1-p_r}{1-\\lambda} & \\lambda < p_r \\le 1 \\end{cases}

with :math:`C_{ch}=\\sqrt{k/R\\,(2/(k+1))^{(k+1)/(k-1)}}` and a discharge coefficient linear in
the pressure ratio, :math:`C_d = c_{d0} + c_{d1} p_r`.
"""

from __future__ import annotations

import math

from numba import njit

AIR_GAS_CONSTANT_J_PER_KG_K = 287.0
AIR_HEAT_CAPACITY_RATIO = 1.4


@njit(cache=True, error_model='numpy', inline='always')
def choked_flow_constant(gas_constant: float, heat_capacity_ratio: float) -> float:
    """C_ch = sqrt(k/R (2/(k+1))^((k+1)/(k-1))) [s K^0.5 / m]; 0.040418 for air."""
    k = heat_capacity_ratio
    return math.sqrt(k / gas_constant * (2.0 / (k + 1.0)) ** ((k + 1.0) / (k - 1.0)))


@njit(cache=True, error_model='numpy', inline='always')
def flow_function(pressure_ratio: float, critical_ratio: float, laminar_ratio: float) -> float:
    """psi(p_r) of ISO 6358 with a linear laminar tail; 1 when choked, 0 at p_r = 1."""
    pr = pressure_ratio
    b = critical_ratio
    if pr <= b:
        return 1.0
    if pr <= laminar_ratio:
        z = (pr - b) / (1.0 - b)
        return math.sqrt(1.0 - z * z)
    if pr >= 1.0:
        return 0.0
    z = (laminar_ratio - b) / (1.0 - b)
    return math.sqrt(1.0 - z * z) * (1.0 - pr) / (1.0 - laminar_ratio)


@njit(cache=True, error_model='numpy', inline='always')
def orifice_mass_flow(area_m2: float, p1_pa: float, t1_k: float, p2_pa: float, t2_k: float,
                      critical_ratio: float, laminar_ratio: float, cd0: float, cd1: float,
                      choked_constant: float) -> float:
    """Signed mass flow [kg/s] from side 1 to side 2 through an orifice of effective area A.

    The upstream side is whichever pressure is higher; its temperature sets the flow.
    """
    if area_m2 <= 0.0:
        return 0.0
    if p1_pa >= p2_pa:
        p_up, p_down, t_up, sign = p1_pa, p2_pa, t1_k, 1.0
    else:
        p_up, p_down, t_up, sign = p2_pa, p1_pa, t2_k, -1.0
    if p_up <= 0.0:
        return 0.0
    pr = p_down / p_up
    cd = cd0 + cd1 * pr
    return sign * cd * area_m2 * choked_constant * p_up / math.sqrt(t_up) * flow_function(
        pr, critical_ratio, laminar_ratio)

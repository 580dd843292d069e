"""The controller's model of valve flow and chamber pressure (seed Eq. 1-4).

This is what the controller believes, not the plant's truth (:mod:`plant_sim.gas`).

Eq. (2): q = A_e C_q C_m p_up / sqrt(T_s), with C_m of Eq. (3), corrected so the subsonic
branch is continuous at lambda (the seed lost the ``/(1-b)``):

.. math::

    C_m = \\begin{cases} C_{ch} & p_r \\le b \\\\
    C_t\\sqrt{\\tfrac{2k}{R(k-1)}}\\sqrt{1-\\left(\\tfrac{p_r-b}{1-b}\\right)^2} & b < p_r \\le \\lambda \\\\
    \\tfrac{p_r-1}{\\lambda-1}\\,C_t\\sqrt{\\tfrac{2k}{R(k-1)}}\\sqrt{1-\\left(\\tfrac{\\lambda-b}{1-b}\\right)^2}
    & \\lambda < p_r \\le 1 \\end{cases}

Eq. (4): C_q = a0 + a1 p_r + a2 p_r^2, one coefficient set per flow path.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numba import njit

from plant_sim.param_spec import param, validate


def subsonic_constant(gas_constant: float, heat_capacity_ratio: float) -> float:
    """sqrt(2k / (R (k-1))) [s K^0.5/m]; 0.156174 for air."""
    k = heat_capacity_ratio
    return math.sqrt(2.0 * k / (gas_constant * (k - 1.0)))


def choked_constant(gas_constant: float, heat_capacity_ratio: float) -> float:
    """sqrt(k/R (2/(k+1))^((k+1)/(k-1))) [s K^0.5/m]; 0.040418 for air."""
    k = heat_capacity_ratio
    return math.sqrt(k / gas_constant * (2.0 / (k + 1.0)) ** ((k + 1.0) / (k - 1.0)))


@dataclass(frozen=True)
class FlowModelParams:
    """Constants of the controller's flow and pressure model (Eq. 1-4)."""

    alpha_in: float = param(1.4, unit='1', lo=0.5, hi=2.0, doc='polytropic factor for charging, Eq. (1)')
    alpha_out: float = param(1.0, unit='1', lo=0.5, hi=2.0, doc='polytropic factor for discharging, Eq. (1)')
    alpha: float = param(1.2, unit='1', lo=0.5, hi=2.0, doc='polytropic factor of the volume change, Eq. (1)')
    critical_ratio: float = param(0.30, unit='1', lo=0.0, hi=0.99, doc='critical pressure ratio b, Eq. (3)')
    laminar_ratio: float = param(0.999, unit='1', lo=0.5, hi=0.99999, doc='lambda of Eq. (3)')
    gas_constant_j_per_kg_k: float = param(287.0, unit='J/(kg K)', lo=100.0, hi=1000.0, doc='R')
    heat_capacity_ratio: float = param(1.4, unit='1', lo=1.0, hi=1.7, lo_open=True, doc='k')

    def __post_init__(self) -> None:
        validate(self, 'FlowModelParams')

    @property
    def c_t(self) -> float:
        """C_t = C_ch / sqrt(2k/(R(k-1))) = 0.2588 for air: the subsonic branch meets the choked value at b."""
        return choked_constant(self.gas_constant_j_per_kg_k, self.heat_capacity_ratio) / subsonic_constant(
            self.gas_constant_j_per_kg_k, self.heat_capacity_ratio)

    @cached_property
    def choked_flow_parameter(self) -> float:
        """C_t sqrt(2k/(R(k-1))), the value of C_m at and below b [s K^0.5/m] (computed once)."""
        return self.c_t * subsonic_constant(self.gas_constant_j_per_kg_k, self.heat_capacity_ratio)

    @cached_property
    def laminar_edge_root(self) -> float:
        """sqrt(1 - ((lambda - b)/(1 - b))^2), the subsonic root at lambda (computed once)."""
        z = (self.laminar_ratio - self.critical_ratio) / (1.0 - self.critical_ratio)
        return math.sqrt(1.0 - z * z)


@njit(cache=True, error_model='numpy')
def flow_parameter_of(pressure_ratio: float, critical_ratio: float, laminar_ratio: float, choked_value: float,
                      laminar_edge_root: float) -> float:
    """C_m(p_r) of Eq. (3), corrected [s K^0.5/m], from the constants of :class:`FlowModelParams`."""
    pr, b, lam = pressure_ratio, critical_ratio, laminar_ratio
    sub = choked_value
    if pr <= b:
        return sub
    if pr <= lam:
        z = (pr - b) / (1.0 - b)
        return sub * math.sqrt(1.0 - z * z)
    if pr >= 1.0:
        return 0.0
    return (pr - 1.0) / (lam - 1.0) * sub * laminar_edge_root


@njit(cache=True, error_model='numpy')
def path_gain_of(p_up_pa: float, p_down_pa: float, temperature_k: float, critical_ratio: float,
                 laminar_ratio: float, choked_value: float, laminar_edge_root: float) -> tuple[float, float]:
    """(C_m p_up / sqrt(T_s), p_r): Eq. (2) per unit of A_e C_q; zero when p_up <= p_down."""
    if p_up_pa <= p_down_pa or p_up_pa <= 0.0:
        return 0.0, 1.0
    pr = p_down_pa / p_up_pa
    return flow_parameter_of(pr, critical_ratio, laminar_ratio, choked_value, laminar_edge_root) * p_up_pa / math.sqrt(
        temperature_k), pr


def flow_parameter(pressure_ratio: float, m: FlowModelParams) -> float:
    """C_m(p_r) of Eq. (3), corrected [s K^0.5/m]."""
    return flow_parameter_of(pressure_ratio, m.critical_ratio, m.laminar_ratio, m.choked_flow_parameter,
                             m.laminar_edge_root)


def flow_coefficient(pressure_ratio: float, beta: Sequence[float] | np.ndarray) -> float:
    """C_q = a0 + a1 p_r + a2 p_r^2, Eq. (4)."""
    return beta[0] + beta[1] * pressure_ratio + beta[2] * pressure_ratio**2


def path_gain(p_up_pa: float, p_down_pa: float, temperature_k: float, m: FlowModelParams) -> tuple[float, float]:
    """(C_m p_up / sqrt(T_s), p_r): Eq. (2) per unit of A_e C_q; zero when p_up <= p_down."""
    return path_gain_of(p_up_pa, p_down_pa, temperature_k, m.critical_ratio, m.laminar_ratio,
                        m.choked_flow_parameter, m.laminar_edge_root)

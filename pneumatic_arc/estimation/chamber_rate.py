"""The rate of chamber B's pressure that the controller's model gives for a valve voltage (Eq. 1-2).

For the Kalman filter driven by the model (:attr:`~pneumatic_arc.estimation.kalman.KalmanParams.model_input`):
over a period with valve B held at u, Eq. (1) with the mass flow of Eq. (2) through the fitted
area map and the nominal C_q = 1 gives

.. math::

    f = \\frac{R T_s}{V_b(x)}\\left(\\alpha_{in} A_{in}(u)\\, \\frac{C_m p_s}{\\sqrt{T_s}}
        - \\alpha_{out} A_{out}(u)\\, \\frac{C_m p_b}{\\sqrt{T_s}}\\right)
        + \\alpha \\frac{p_b A_b \\dot x}{V_b(x)},\\qquad V_b = V_{b0} + A_b (L - x),

at the period's start (p_b, p_s the filters' estimates, x and x' as measured). It knows what
the controllers know (:class:`~pneumatic_arc.control.chamber_model.ChamberModel`, the area map,
the flow model) and nothing of the spool's lag, its play or the true C_q: the filter's rate error
d, a random walk, takes what the model misses.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from pneumatic_arc.control.area_map import AreaMap, grid_areas
from pneumatic_arc.control.chamber_model import (
    C_ALPHA,
    C_ALPHA_IN,
    C_ALPHA_OUT,
    C_AREA,
    C_B,
    C_CHOKED,
    C_EDGE,
    C_LAM,
    C_P_AMB,
    C_RT,
    C_STROKE,
    C_TS,
    C_V0,
    ChamberModel,
    model_constants,
)
from pneumatic_arc.control.flow_model import FlowModelParams, path_gain_of


@njit(cache=True, error_model='numpy')
def chamber_b_rate(c: np.ndarray, grid: np.ndarray, voltage_v: float, pressure_b_pa: float, supply_pa: float,
                   position_m: float, velocity_m_per_s: float) -> float:
    """dp_b/dt [Pa/s] of the model for valve B held at ``voltage_v`` (module docstring; ``c`` from
    :func:`~pneumatic_arc.control.chamber_model.model_constants`); 0 for a voltage that is not finite
    (no command applied yet)."""
    if not math.isfinite(voltage_v):
        return 0.0
    area = c[C_AREA]
    volume = c[C_V0] + area * (c[C_STROKE] - max(0.0, min(c[C_STROKE], position_m)))
    g_in, _ = path_gain_of(supply_pa, pressure_b_pa, c[C_TS], c[C_B], c[C_LAM], c[C_CHOKED], c[C_EDGE])
    g_out, _ = path_gain_of(pressure_b_pa, c[C_P_AMB], c[C_TS], c[C_B], c[C_LAM], c[C_CHOKED], c[C_EDGE])
    a_in, a_out = grid_areas(grid, voltage_v)
    q = c[C_ALPHA_IN] * a_in * g_in - c[C_ALPHA_OUT] * a_out * g_out
    return c[C_RT] / volume * q + c[C_ALPHA] * pressure_b_pa * area * velocity_m_per_s / volume


@njit(cache=True, error_model='numpy')
def chamber_a_rate(c: np.ndarray, grid: np.ndarray, voltage_v: float, pressure_a_pa: float, supply_pa: float,
                   position_m: float, velocity_m_per_s: float) -> float:
    """dp_a/dt [Pa/s] of the model for valve A held at ``voltage_v``: chamber B's rate at the mirrored
    position L - x and velocity -x' (V_a = V_0 + A x is V_b there, and so is the volume-change term)."""
    return chamber_b_rate(c, grid, voltage_v, pressure_a_pa, supply_pa, c[C_STROKE] - position_m, -velocity_m_per_s)


class ChamberRate:
    """:func:`chamber_b_rate` for one chamber model, area map and flow model."""

    def __init__(self, chamber: ChamberModel, area_map: AreaMap, model: FlowModelParams) -> None:
        self.constants = model_constants(chamber, model)
        self.grid = area_map.grid

    def __call__(self, voltage_v: float, pressure_b_pa: float, supply_pa: float, position_m: float,
                 velocity_m_per_s: float) -> float:
        """dp_b/dt [Pa/s] for valve B held at ``voltage_v`` from this state."""
        return chamber_b_rate(self.constants, self.grid, float(voltage_v), float(pressure_b_pa), float(supply_pa),
                              float(position_m), float(velocity_m_per_s))

    def chamber_a(self, voltage_v: float, pressure_a_pa: float, supply_pa: float, position_m: float,
                  velocity_m_per_s: float) -> float:
        """dp_a/dt [Pa/s] for valve A held at ``voltage_v`` from this state (:func:`chamber_a_rate`)."""
        return chamber_a_rate(self.constants, self.grid, float(voltage_v), float(pressure_a_pa), float(supply_pa),
                              float(position_m), float(velocity_m_per_s))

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
from pneumatic_arc.control.chamber_model import ChamberModel
from pneumatic_arc.control.flow_model import FlowModelParams, path_gain_of

(R_AREA, R_V0, R_STROKE, R_RT, R_ALPHA, R_ALPHA_IN, R_ALPHA_OUT, R_P_AMB, R_TS, R_B, R_LAM, R_CHOKED,
 R_EDGE) = range(13)
N_RATE_CONSTANTS = 13


def rate_constants(chamber: ChamberModel, model: FlowModelParams) -> np.ndarray:
    """Geometry and flow model packed for :func:`chamber_b_rate`."""
    c, m = chamber, model
    return np.array([c.piston_area_m2, c.dead_volume_m3, c.stroke_m, m.gas_constant_j_per_kg_k * c.supply_temperature_k,
                     m.alpha, m.alpha_in, m.alpha_out, c.ambient_pressure_pa, c.supply_temperature_k,
                     m.critical_ratio, m.laminar_ratio, m.choked_flow_parameter, m.laminar_edge_root])


@njit(cache=True, error_model='numpy')
def chamber_b_rate(c: np.ndarray, grid: np.ndarray, voltage_v: float, pressure_b_pa: float, supply_pa: float,
                   position_m: float, velocity_m_per_s: float) -> float:
    """dp_b/dt [Pa/s] of the model for valve B held at ``voltage_v`` (module docstring); 0 for a
    voltage that is not finite (no command applied yet)."""
    if not math.isfinite(voltage_v):
        return 0.0
    area = c[R_AREA]
    volume = c[R_V0] + area * (c[R_STROKE] - max(0.0, min(c[R_STROKE], position_m)))
    g_in, _ = path_gain_of(supply_pa, pressure_b_pa, c[R_TS], c[R_B], c[R_LAM], c[R_CHOKED], c[R_EDGE])
    g_out, _ = path_gain_of(pressure_b_pa, c[R_P_AMB], c[R_TS], c[R_B], c[R_LAM], c[R_CHOKED], c[R_EDGE])
    a_in, a_out = grid_areas(grid, voltage_v)
    q = c[R_ALPHA_IN] * a_in * g_in - c[R_ALPHA_OUT] * a_out * g_out
    return c[R_RT] / volume * q + c[R_ALPHA] * pressure_b_pa * area * velocity_m_per_s / volume


class ChamberRate:
    """:func:`chamber_b_rate` for one chamber model, area map and flow model."""

    def __init__(self, chamber: ChamberModel, area_map: AreaMap, model: FlowModelParams) -> None:
        self.constants = rate_constants(chamber, model)
        self.grid = area_map.grid

    def __call__(self, voltage_v: float, pressure_b_pa: float, supply_pa: float, position_m: float,
                 velocity_m_per_s: float) -> float:
        """dp_b/dt [Pa/s] for valve B held at ``voltage_v`` from this state."""
        return chamber_b_rate(self.constants, self.grid, float(voltage_v), float(pressure_b_pa), float(supply_pa),
                              float(position_m), float(velocity_m_per_s))

"""Valve A open loop: the flow the desired motion needs, from the model, position never fed back.

For a motion reference x_d(t) with velocity v_d and acceleration a_d, valve A delivers the flow
that keeps chamber A's pressure while its volume grows at the desired rate, a p_a A v_d / (R T)
(Eq. 1 written for chamber A), plus a slow pull of p_a toward the pressure that balances chamber
B, friction and inertia,

    q_a = a p_a A v_d / (R T) + V_a / (R T) k_a (p_ad - p_a),
    p_ad = p_b + (m a_d + F_c tanh(v_d / v_t) + b v_d) / A,   V_a = V_a0 + A x,

inverted for u_a with the nominal C_q = 1 and the fitted area map (the same Step 3 as ARC's).
Where the reference asks for no motion (``active`` false) valve A vents chamber A (0 V); a
reference that is a table of valve A voltages is played as it is.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from plant_sim.param_spec import param, validate
from pneumatic_arc.control import period_inputs as pi
from pneumatic_arc.control.area_map import AreaMap, grid_invert
from pneumatic_arc.control.chamber_model import (
    C_ALPHA,
    C_ALPHA_IN,
    C_ALPHA_OUT,
    C_AREA,
    C_B,
    C_BV,
    C_CHOKED,
    C_EDGE,
    C_FC,
    C_LAM,
    C_MASS,
    C_P_AMB,
    C_RT,
    C_STROKE,
    C_TS,
    C_V0,
    ChamberModel,
    model_constants,
)
from pneumatic_arc.control.flow_model import FlowModelParams, path_gain_of

VENT_V = 0.0
"""Valve A's voltage where the reference asks for no motion: chamber A open to the exhaust."""
FRICTION_SMOOTHING_M_PER_S = 0.005
"""v_t of tanh(v_d / v_t): the Coulomb friction's sign, smoothed about zero desired velocity."""
C_PULL = 16
"""Slot of k_a after the chamber model's constants (:func:`~pneumatic_arc.control.chamber_model.model_constants`)."""
O_VOLTAGE = 0
N_OUTPUT = 1


@dataclass(frozen=True)
class OpenLoopParams:
    """The one setting of the open loop."""

    pressure_pull_per_s: float = param(10.0, unit='1/s', lo=0.0, hi=1e3,
                                       doc='k_a: how fast p_a is pulled toward p_ad; small, so the volume-flow '
                                           'feed-forward dominates')

    def __post_init__(self) -> None:
        validate(self, 'OpenLoopParams')


def constants(params: OpenLoopParams, chamber: ChamberModel, model: FlowModelParams) -> np.ndarray:
    """The chamber and flow model packed for :func:`flow_command_v`, then k_a."""
    return np.append(model_constants(chamber, model), params.pressure_pull_per_s)


@njit(cache=True, error_model='numpy')
def flow_command_v(c: np.ndarray, grid: np.ndarray, pressure_a_pa: float, pressure_b_pa: float, supply_pa: float,
                   position_m: float, v_d: float, a_d: float) -> float:
    """Valve A voltage [V] for the desired velocity and acceleration (module docstring)."""
    area, rt = c[C_AREA], c[C_RT]
    friction = c[C_FC] * math.tanh(v_d / FRICTION_SMOOTHING_M_PER_S) + c[C_BV] * v_d
    p_ad = pressure_b_pa + (c[C_MASS] * a_d + friction) / area
    stroke = c[C_STROKE]
    vol_a = c[C_V0] + area * max(0.0, min(stroke, position_m))  # V_a = V_a0 + A x
    q_a = c[C_ALPHA] * pressure_a_pa * area * v_d / rt + vol_a / rt * c[C_PULL] * (p_ad - pressure_a_pa)
    g_in, _ = path_gain_of(supply_pa, pressure_a_pa, c[C_TS], c[C_B], c[C_LAM], c[C_CHOKED], c[C_EDGE])
    g_out, _ = path_gain_of(pressure_a_pa, c[C_P_AMB], c[C_TS], c[C_B], c[C_LAM], c[C_CHOKED], c[C_EDGE])
    voltage, _ = grid_invert(grid, q_a, c[C_ALPHA_IN] * g_in, c[C_ALPHA_OUT] * g_out)
    return voltage


@njit(cache=True, error_model='numpy')
def open_loop_step(c: np.ndarray, grid: np.ndarray, inp: np.ndarray, out: np.ndarray) -> None:
    """One period: a voltage table's value where the reference has one, else the flow law while the
    reference is active, else :data:`VENT_V` (module docstring)."""
    if math.isfinite(inp[pi.U_A_D]):
        out[O_VOLTAGE] = inp[pi.U_A_D]
    elif inp[pi.MOTION_ACTIVE] > 0.5:
        out[O_VOLTAGE] = flow_command_v(c, grid, inp[pi.P_A_M], inp[pi.P_B_M], inp[pi.P_S], inp[pi.X_M],
                                        inp[pi.V_D], inp[pi.A_D])
    else:
        out[O_VOLTAGE] = VENT_V


class OpenLoopController:
    """Valve A's open loop for one chamber model, area map and flow model (module docstring)."""

    def __init__(self, params: OpenLoopParams, chamber: ChamberModel, area_map: AreaMap,
                 model: FlowModelParams) -> None:
        self.chamber, self.area_map, self.model = chamber, area_map, model
        self.state = np.zeros(1)
        self.set_params(params)

    def set_params(self, params: OpenLoopParams) -> None:
        """New settings from the next step on."""
        self.params = params
        self.constants = constants(params, self.chamber, self.model)

    def lead_step(self, step: int, period_s: float, last_step: int) -> int:
        """The open loop reads no reference ahead."""
        return step

    def step(self, inp: np.ndarray) -> float:
        """Valve A's voltage [V] for one period's inputs (:mod:`~pneumatic_arc.control.period_inputs`)."""
        out = np.empty(N_OUTPUT)
        open_loop_step(self.constants, self.area_map.grid, inp, out)
        return float(out[O_VOLTAGE])

"""Chamber A's open-loop motion (scenario ``motion:``): the disturbance chamber B must reject.

``back_and_forth`` moves the carriage out by ``travel_m`` and back between start_s and end_s
along x_d = x0 + travel (1 - cos(2 pi (t - start_s)/(end_s - start_s))) / 2. Position is never
fed back. Valve A's voltage comes from the flow model: the flow that keeps chamber A's pressure
while its volume grows at the desired rate, a p_a A v_d / (R T) (Eq. 1 written for chamber A),
plus a slow pull of p_a toward the pressure that balances chamber B, friction and inertia,

    q_a = a p_a A v_d / (R T) + V_a / (R T) k_a (p_ad - p_a),
    p_ad = p_b + (m a_d + F_c tanh(v_d / v_s) + b v_d) / A,

inverted for u_a with the nominal C_q = 1 and the fitted area map. Outside the motion
interval valve A vents chamber A (0 V). ``csv`` plays a table of valve A voltages.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numba import njit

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
PRESSURE_PULL_PER_S = 10.0
"""k_a: how fast p_a is pulled toward p_ad; small, so the volume-flow feed-forward dominates."""


@dataclass(frozen=True)
class NoMotion:
    """Chamber A vented throughout."""

    def command(self, t: float, pressure_a_pa: float, pressure_b_pa: float, supply_pa: float,
                position_m: float) -> float:
        """Valve A voltage [V]."""
        return VENT_V

    def desired_position(self, t: float) -> float | None:
        """x_d(t) [m], or None where the motion defines none."""
        return None

    def desired_positions(self, first_step: int, points: int, period_s: float) -> np.ndarray:
        """x_d [m] at t = (first_step + i) period_s for i < points; NaN where the motion defines none."""
        return np.full(points, math.nan)


@njit(cache=True, error_model='numpy')
def flow_command_v(c: np.ndarray, grid: np.ndarray, pressure_a_pa: float, pressure_b_pa: float, supply_pa: float,
                   position_m: float, v_d: float, a_d: float) -> float:
    """Valve A voltage [V] for the desired velocity and acceleration (module docstring)."""
    area, rt = c[C_AREA], c[C_RT]
    friction = c[C_FC] * math.tanh(v_d / 0.005) + c[C_BV] * v_d
    p_ad = pressure_b_pa + (c[C_MASS] * a_d + friction) / area
    stroke = c[C_STROKE]
    vol_a = c[C_V0] + area * max(0.0, min(stroke, position_m))  # V_a = V_a0 + A x
    q_a = c[C_ALPHA] * pressure_a_pa * area * v_d / rt + vol_a / rt * PRESSURE_PULL_PER_S * (p_ad - pressure_a_pa)
    g_in, _ = path_gain_of(supply_pa, pressure_a_pa, c[C_TS], c[C_B], c[C_LAM], c[C_CHOKED], c[C_EDGE])
    g_out, _ = path_gain_of(pressure_a_pa, c[C_P_AMB], c[C_TS], c[C_B], c[C_LAM], c[C_CHOKED], c[C_EDGE])
    voltage, _ = grid_invert(grid, q_a, c[C_ALPHA_IN] * g_in, c[C_ALPHA_OUT] * g_out)
    return voltage


@njit(cache=True, error_model='numpy')
def kinematics(start_s: float, end_s: float, travel_m: float, initial_position_m: float,
               t: float) -> tuple[float, float, float]:
    """(x_d [m], v_d [m/s], a_d [m/s^2]) of the out-and-back motion (module docstring)."""
    if t <= start_s or t >= end_s:
        return initial_position_m, 0.0, 0.0
    w = 2.0 * math.pi / (end_s - start_s)
    phase = w * (t - start_s)
    half = 0.5 * travel_m
    return (initial_position_m + half * (1.0 - math.cos(phase)), half * w * math.sin(phase),
            half * w * w * math.cos(phase))


@njit(cache=True, error_model='numpy')
def positions(start_s: float, end_s: float, travel_m: float, initial_position_m: float, first_step: int,
              points: int, period_s: float) -> np.ndarray:
    """x_d [m] of :func:`kinematics` at t = (first_step + i) period_s for i < points."""
    x = np.empty(points)
    for i in range(points):
        x[i] = kinematics(start_s, end_s, travel_m, initial_position_m, (first_step + i) * period_s)[0]
    return x


@njit(cache=True, error_model='numpy')
def active(start_s: float, end_s: float, t: float) -> bool:
    """The flow model drives valve A at ``t``: start_s <= t < end_s."""
    return not (t < start_s or t >= end_s)


@dataclass(frozen=True)
class BackAndForthMotion:
    """Out and back once by ``travel_m`` between ``start_s`` and ``end_s`` (see module docstring)."""

    start_s: float
    end_s: float
    travel_m: float
    initial_position_m: float
    chamber: ChamberModel
    area_map: AreaMap
    model: FlowModelParams

    def kinematics(self, t: float) -> tuple[float, float, float]:
        """(x_d [m], v_d [m/s], a_d [m/s^2])."""
        return kinematics(self.start_s, self.end_s, self.travel_m, self.initial_position_m, float(t))

    def desired_position(self, t: float) -> float | None:
        """x_d(t) [m]."""
        return self.kinematics(t)[0]

    def desired_positions(self, first_step: int, points: int, period_s: float) -> np.ndarray:
        """x_d [m] at t = (first_step + i) period_s for i < points (one compiled loop)."""
        return positions(self.start_s, self.end_s, self.travel_m, self.initial_position_m, first_step, points,
                         period_s)

    def active(self, t: float) -> bool:
        """Valve A follows the flow model at ``t``; outside [start_s, end_s) it vents."""
        return active(self.start_s, self.end_s, t)

    @cached_property
    def constants(self) -> np.ndarray:
        """The chamber and flow model packed for :func:`flow_command_v`."""
        return model_constants(self.chamber, self.model)

    def command(self, t: float, pressure_a_pa: float, pressure_b_pa: float, supply_pa: float,
                position_m: float) -> float:
        """Valve A voltage [V] from the flow model (see module docstring)."""
        if not self.active(t):
            return VENT_V
        _, v_d, a_d = self.kinematics(t)
        return flow_command_v(self.constants, self.area_map.grid, pressure_a_pa, pressure_b_pa, supply_pa,
                              position_m, v_d, a_d)


@dataclass(frozen=True)
class CsvMotion:
    """Valve A voltage played from a table (linear interpolation, held at the ends)."""

    time_s: np.ndarray
    voltage_v: np.ndarray

    def command(self, t: float, pressure_a_pa: float, pressure_b_pa: float, supply_pa: float,
                position_m: float) -> float:
        """Valve A voltage [V]."""
        return float(np.interp(t, self.time_s, self.voltage_v))

    def desired_position(self, t: float) -> float | None:
        """A voltage table defines no desired position."""
        return None

    def desired_positions(self, first_step: int, points: int, period_s: float) -> np.ndarray:
        """A voltage table defines no desired position: NaN throughout."""
        return np.full(points, math.nan)


Motion = NoMotion | BackAndForthMotion | CsvMotion


@dataclass(frozen=True)
class MotionPlan:
    """A motion for the compiled closed loop: out and back (``back_and_forth``, with ``interval``
    = start_s, end_s, travel_m, x0 and the flow model's ``constants`` and ``grid``), or valve A
    voltages period by period (``voltage_v``, worked out by the motion's own ``command``)."""

    back_and_forth: bool
    interval: np.ndarray
    constants: np.ndarray
    grid: np.ndarray
    voltage_v: np.ndarray


def plan(motion: Motion, times_s: np.ndarray) -> MotionPlan:
    """``motion`` over a run whose periods start at ``times_s``."""
    if isinstance(motion, BackAndForthMotion):
        m = motion
        return MotionPlan(True, np.array([m.start_s, m.end_s, m.travel_m, m.initial_position_m]), m.constants,
                          m.area_map.grid, np.zeros(0))
    volts = np.array([motion.command(t, math.nan, math.nan, math.nan, math.nan) for t in times_s.tolist()])
    return MotionPlan(False, np.zeros(4), np.zeros(16), np.zeros((3, 2)), volts)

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

import numpy as np

from pneumatic_arc.control.area_map import AreaMap
from pneumatic_arc.control.chamber_model import ChamberModel
from pneumatic_arc.control.flow_model import FlowModelParams, path_gain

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
        if t <= self.start_s or t >= self.end_s:
            return self.initial_position_m, 0.0, 0.0
        w = 2.0 * math.pi / (self.end_s - self.start_s)
        phase = w * (t - self.start_s)
        half = 0.5 * self.travel_m
        return (self.initial_position_m + half * (1.0 - math.cos(phase)), half * w * math.sin(phase),
                half * w * w * math.cos(phase))

    def desired_position(self, t: float) -> float | None:
        """x_d(t) [m]."""
        return self.kinematics(t)[0]

    def command(self, t: float, pressure_a_pa: float, pressure_b_pa: float, supply_pa: float,
                position_m: float) -> float:
        """Valve A voltage [V] from the flow model (see module docstring)."""
        if t < self.start_s or t >= self.end_s:
            return VENT_V
        c, m = self.chamber, self.model
        _, v_d, a_d = self.kinematics(t)
        area = c.piston_area_m2
        rt = m.gas_constant_j_per_kg_k * c.supply_temperature_k
        friction = c.coulomb_friction_n * math.tanh(v_d / 0.005) + c.viscous_friction_ns_per_m * v_d
        p_ad = pressure_b_pa + (c.moving_mass_kg * a_d + friction) / area
        vol_a = c.volume_a_m3(position_m)
        q_a = m.alpha * pressure_a_pa * area * v_d / rt + vol_a / rt * PRESSURE_PULL_PER_S * (p_ad - pressure_a_pa)
        g_in, _ = path_gain(supply_pa, pressure_a_pa, c.supply_temperature_k, m)
        g_out, _ = path_gain(pressure_a_pa, c.ambient_pressure_pa, c.supply_temperature_k, m)
        voltage, _ = self.area_map.invert(q_a, m.alpha_in * g_in, m.alpha_out * g_out)
        return voltage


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


Motion = NoMotion | BackAndForthMotion | CsvMotion

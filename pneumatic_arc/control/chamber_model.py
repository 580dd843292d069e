"""What the controllers know of the cylinder: catalogue geometry and the gas conditions.

The rig engineer knows bore, stroke, dead volume and the supply temperature; the controller is
not told the tube, the valve's true area or the friction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from plant_sim.params import PlantParams
from pneumatic_arc.control.flow_model import FlowModelParams


@dataclass(frozen=True)
class ChamberModel:
    """Geometry of chamber B (and A) as the controller models it (SI)."""

    bore_m: float
    stroke_m: float
    dead_volume_m3: float
    supply_temperature_k: float
    ambient_pressure_pa: float
    moving_mass_kg: float
    coulomb_friction_n: float
    viscous_friction_ns_per_m: float
    static_friction_n: float
    """The breakaway force a catalogue gives for the cylinder (at least the Coulomb friction)."""

    @classmethod
    def from_plant(cls, p: PlantParams) -> ChamberModel:
        """The catalogue values of a rig described by PlantParams (no hidden effects)."""
        return cls(p.bore_m, p.stroke_m, p.dead_volume_m3, p.ambient_temperature_k, p.ambient_pressure_pa,
                   p.moving_mass_kg, p.coulomb_friction_n, p.viscous_friction_ns_per_m, p.static_friction_n)

    @property
    def piston_area_m2(self) -> float:
        """A_b = A_a = pi d^2 / 4 [m^2]."""
        return math.pi * self.bore_m**2 / 4.0

    def volume_a_m3(self, position_m: float) -> float:
        """V_a = V_a0 + A x [m^3]."""
        return self.dead_volume_m3 + self.piston_area_m2 * max(0.0, min(self.stroke_m, position_m))

    def volume_b_m3(self, position_m: float) -> float:
        """V_b = V_b0 + A_b (L - x) [m^3]: moving toward B compresses B."""
        return self.dead_volume_m3 + self.piston_area_m2 * (self.stroke_m - max(0.0, min(self.stroke_m, position_m)))


(C_AREA, C_RT, C_FC, C_BV, C_MASS, C_ALPHA, C_V0, C_STROKE, C_ALPHA_IN, C_ALPHA_OUT, C_P_AMB, C_TS, C_B, C_LAM,
 C_CHOKED, C_EDGE) = range(16)


def model_constants(chamber: ChamberModel, model: FlowModelParams) -> np.ndarray:
    """Geometry, friction and flow model packed for the compiled functions that use the controller's
    model of a chamber (valve A's open-loop command, the Kalman filter's model rate): slots ``C_*``."""
    c, m = chamber, model
    return np.array([c.piston_area_m2, m.gas_constant_j_per_kg_k * c.supply_temperature_k, c.coulomb_friction_n,
                     c.viscous_friction_ns_per_m, c.moving_mass_kg, m.alpha, c.dead_volume_m3, c.stroke_m,
                     m.alpha_in, m.alpha_out, c.ambient_pressure_pa, c.supply_temperature_k, m.critical_ratio,
                     m.laminar_ratio, m.choked_flow_parameter, m.laminar_edge_root])

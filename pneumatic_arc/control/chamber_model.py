"""What the controllers know of the cylinder: catalogue geometry and the gas conditions.

The rig engineer knows bore, stroke, dead volume and the supply temperature; the controller is
not told the tube, the valve's true area or the friction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from plant_sim.params import PlantParams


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

    @classmethod
    def from_plant(cls, p: PlantParams) -> ChamberModel:
        """The catalogue values of a rig described by PlantParams (no hidden effects)."""
        return cls(p.bore_m, p.stroke_m, p.dead_volume_m3, p.ambient_temperature_k, p.ambient_pressure_pa,
                   p.moving_mass_kg, p.coulomb_friction_n, p.viscous_friction_ns_per_m)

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

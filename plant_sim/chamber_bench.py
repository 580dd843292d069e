"""A chamber test on the simulated rig: the measurement behind the polytropic factors of Eq. (1).

The carriage rests against chamber A's end stop (chamber A vented, so chamber B's pressure holds
it there) and chamber B's volume is fixed, so Eq. (1) reduces to dp_b/dt = a R T_s / V_b * q. Valve
B is stepped from its closed centre to a fixed voltage and chamber B charges (or discharges)
between two pressures while the pressure sensor and a mass totaliser at the chamber port (relative
error drawn from the generator) are read every period: the same test a rig engineer runs with a
flow meter in the line.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from plant_sim import plant as rig_model
from plant_sim.params import PlantParams


@dataclass(frozen=True)
class ChamberTest:
    """One charging or discharging run of chamber B at a held valve voltage (absolute pressures)."""

    voltage_v: float
    time_s: np.ndarray
    pressure_pa: np.ndarray
    """Measured chamber B pressure, one sample per period from the valve step on."""
    delivered_mass_kg: np.ndarray
    """Totaliser: mass that entered chamber B since the valve step (negative when discharging)."""
    volume_m3: float
    supply_temperature_k: float


def run_test(params: PlantParams, voltage_v: float, start_pa: float, stop_pa: float, *, seed: int,
             period_s: float = 1e-3, timeout_s: float = 10.0, meter_noise_relative: float = 0.005) -> ChamberTest:
    """Step valve B to ``voltage_v`` with chamber B at ``start_pa`` (settled for 0.2 s at the closed
    centre) and sample until its pressure passes ``stop_pa`` or ``timeout_s`` runs out."""
    p = dataclasses.replace(params, initial_position_m=0.0, initial_pressure_b_pa=start_pa,
                            initial_pressure_a_pa=params.ambient_pressure_pa)
    rig = rig_model.Plant(p, seed=seed)
    rng = np.random.default_rng(seed + 1)
    for _ in range(round(0.2 / period_s)):
        rig.step(0.0, 5.0, period_s)
    rising = stop_pa > start_pa
    m0 = rig.state[rig_model.MB]
    pressure, mass = [], []
    for _ in range(round(timeout_s / period_s)):
        rig.step(0.0, voltage_v, period_s)
        pressure.append(rig.measure().pressure_b_pa)
        mass.append(rig.state[rig_model.MB] - m0)
        true_p = rig.state[rig_model.PB]
        if (true_p >= stop_pa) if rising else (true_p <= stop_pa):
            break
    delivered = np.asarray(mass) * (1.0 + meter_noise_relative * rng.standard_normal(len(mass)))
    return ChamberTest(voltage_v, period_s * np.arange(1, len(pressure) + 1), np.asarray(pressure), delivered,
                       p.dead_volume_m3 + p.piston_area_m2 * p.stroke_m, p.ambient_temperature_k)

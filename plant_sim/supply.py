"""Air supply: an ideal regulator feeding a reservoir through the line restriction.

The reservoir is isothermal at ambient temperature, dp_s/dt = R T / V_r (q_reg - q_valves); the
line's restriction makes the supply pressure droop under heavy flow, as the seed observed
(7-9 % there; 1-5 % with the defaults here).
"""

from __future__ import annotations

from numba import njit


@njit(cache=True, error_model='numpy', inline='always')
def reservoir_pressure_rate(regulator_flow_kg_s: float, valve_draw_kg_s: float, volume_m3: float,
                            gas_constant: float, temperature_k: float) -> float:
    """dp_s/dt [Pa/s] of the isothermal supply reservoir."""
    return gas_constant * temperature_k / volume_m3 * (regulator_flow_kg_s - valve_draw_kg_s)

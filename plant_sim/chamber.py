"""One cylinder chamber: mass and energy balance of an ideal gas with heat exchange to the wall.

With the chamber's mass m and pressure p as states and T = p V / (m R):

.. math::

    \\dot m = q, \\qquad
    \\dot p = \\frac{k R}{V}\\left(T_{in}\\,q^{+} - T\\,q^{-}\\right)
              + \\frac{k-1}{V}\\,h A_w (T_w - T) - k\\,\\frac{p}{V}\\dot V,

where q is the net mass flow into the chamber, split into its inflow q+ (entering at T_in) and
outflow q- (leaving at the chamber temperature). The seed's Eq. (1) approximates this with
fixed polytropic factors (a_in = 1.4, a_out = 1.0, a = 1.2); this is the truth it approximates.
"""

from __future__ import annotations

import math

from numba import njit


@njit(cache=True, error_model='numpy', inline='always')
def wall_area_m2(volume_m3: float, bore_m: float) -> float:
    """Inner wall area of a cylindrical chamber of the given volume (barrel plus both ends)."""
    piston_area = math.pi * bore_m * bore_m / 4.0
    length = volume_m3 / piston_area
    return math.pi * bore_m * length + 2.0 * piston_area


@njit(cache=True, error_model='numpy', inline='always')
def carried_enthalpy(flow_kg_s: float, upstream_temperature_k: float, downstream_temperature_k: float) -> float:
    """Enthalpy over c_p [K kg/s] a flow carries from upstream to downstream (negative: the other way):
    the gas crosses at the temperature of the volume it leaves."""
    return flow_kg_s * (upstream_temperature_k if flow_kg_s >= 0.0 else downstream_temperature_k)


@njit(cache=True, error_model='numpy', inline='always')
def pressure_rate(pressure_pa: float, mass_kg: float, volume_m3: float, volume_rate_m3_s: float,
                  net_inflow_kg_s: float, inflow_temperature_k: float, wall_temperature_k: float,
                  heat_transfer_coefficient: float, wall_area: float, gas_constant: float,
                  heat_capacity_ratio: float) -> float:
    """dp/dt [Pa/s] of the chamber (see module docstring)."""
    temperature = pressure_pa * volume_m3 / (mass_kg * gas_constant)
    enthalpy_term = carried_enthalpy(net_inflow_kg_s, inflow_temperature_k, temperature)
    return pressure_rate_of_enthalpy(pressure_pa, mass_kg, volume_m3, volume_rate_m3_s, enthalpy_term,
                                     wall_temperature_k, heat_transfer_coefficient, wall_area, gas_constant,
                                     heat_capacity_ratio)


@njit(cache=True, error_model='numpy', inline='always')
def pressure_rate_of_enthalpy(pressure_pa: float, mass_kg: float, volume_m3: float, volume_rate_m3_s: float,
                              enthalpy_flow_k_kg_s: float, wall_temperature_k: float,
                              heat_transfer_coefficient: float, wall_area: float, gas_constant: float,
                              heat_capacity_ratio: float) -> float:
    """dp/dt [Pa/s] for a given enthalpy inflow over c_p, sum q T [K kg/s] (the module docstring's
    T_in q+ - T q-, when the caller decides at which temperature the gas crosses)."""
    k = heat_capacity_ratio
    temperature = pressure_pa * volume_m3 / (mass_kg * gas_constant)
    heat_w = heat_transfer_coefficient * wall_area * (wall_temperature_k - temperature)
    return (k * gas_constant * enthalpy_flow_k_kg_s + (k - 1.0) * heat_w
            - k * pressure_pa * volume_rate_m3_s) / volume_m3

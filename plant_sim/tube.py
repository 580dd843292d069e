"""Pneumatic line between valve and chamber: a lumped model of the distributed line.

After Richer and Hurmuzlu (2000), the line delays a pressure wave by L/c and attenuates it with
friction. Here the tube is cut into ``n`` segments, each a volume node followed by an inertial
flow element. A node is an open volume with its own gas, balanced as a chamber is (mass, energy,
heat to the wall at ambient temperature; :mod:`plant_sim.chamber`):

.. math::

    \\dot m_i = q_{i-1} - q_i, \\qquad
    \\dot p_i = \\frac{k R}{V_i}(T_{i-1,i}\\,q_{i-1} - T_{i,i+1}\\,q_i)
                + \\frac{k-1}{V_i}\\,h A_i (T_w - T_i), \\qquad
    \\dot q_i = \\frac{A_t}{l}\\,(p_i - p_{i+1} - \\Delta p_f(q_i)),

with T_i = p_i V_i / (m_i R) and each flow at the temperature of the node it leaves.

**Which wave speed, and why adiabatic.** Linearised about rest (p0, T0, no flow), the first two
give p_i' = k R T0 / V (q_{i-1} - q_i) as long as the wall has no time to exchange heat with the
gas of a wave, and with the third the telegraph equation of a wave at

.. math::  c = \\sqrt{k R T_0}

(343 m/s at 293 K: 2.9 ms per metre).

The heat reaches the core of the tube by diffusion in about r^2 / alpha: for a 4 mm tube at
1-6 bar (alpha = 2.2e-5 m^2/s at 1 bar, falling as 1/p) that is 0.2-1 s, against the 3 ms a wave
takes through a metre. So waves travel adiabatically (Richer and Hurmuzlu use sqrt(k R T) too),
while the gas the tube stores cools back to the wall in about rho c_v D / (4 h) (0.04-0.2 s at
1-6 bar; h = Nu k_gas / D = 24 W/(m^2 K) with the laminar, fully developed Nu = 3.66). The
former model held every node at the wall temperature, which gives sqrt(R T) = 290 m/s, 18 %
slow. The friction loss
:math:`\\Delta p_f` is the larger of the laminar (Hagen-Poiseuille, 32 mu l v / D^2) and
turbulent (Blasius) laws.
"""

from __future__ import annotations

import math

from numba import njit

LAMINAR_CERTAIN_BELOW = 1000.0
"""Reynolds number below which the laminar loss is the larger for sure: |turbulent / laminar| =
0.158 / 32 Re^0.75, 0.88 at Re = 1000 (equal at Re = 1190), so the power need not be taken."""


@njit(cache=True, error_model='numpy', inline='always')
def friction_pressure_loss(mass_flow_kg_s: float, density_kg_m3: float, segment_length_m: float,
                           diameter_m: float, viscosity_pa_s: float) -> float:
    """Signed pressure loss [Pa] of one segment carrying ``mass_flow_kg_s``.

    With v = q / (rho A): laminar 32 mu l v / D^2, Re = rho |v| D / mu = |q| D / (A mu), and
    Blasius f = 0.316 Re^-0.25, dp = f (l/D) rho v|v| / 2 = 0.158 Re^-0.25 l q|q| / (D A^2 rho),
    the larger of the two. Written so each call divides twice; the factors of the segment alone
    are worked out once per loop by the compiler (the same in every call)."""
    q, rho, seg, d, mu = mass_flow_kg_s, density_kg_m3, segment_length_m, diameter_m, viscosity_pa_s
    area = math.pi * d * d / 4.0
    laminar = 32.0 * mu * seg / (d * d * area) * (q / rho)
    reynolds = abs(q) * (d / (area * mu))
    if reynolds < LAMINAR_CERTAIN_BELOW:
        return laminar
    turbulent = 0.158 * seg / (d * area * area) * (q * abs(q)) / (rho * math.sqrt(math.sqrt(reynolds)))
    return laminar if abs(laminar) > abs(turbulent) else turbulent


def wave_speed_m_per_s(gas_constant: float, heat_capacity_ratio: float, temperature_k: float) -> float:
    """Speed of a small pressure wave in the line, sqrt(k R T) [m/s] (module docstring)."""
    return math.sqrt(heat_capacity_ratio * gas_constant * temperature_k)


def film_coefficient_w_per_m2_k(nusselt: float, conductivity_w_per_m_k: float, diameter_m: float) -> float:
    """h = Nu k_gas / D of the gas to the tube wall [W/(m^2 K)]."""
    return nusselt * conductivity_w_per_m_k / diameter_m


@njit(cache=True, error_model='numpy', inline='always')
def node_pressure_rate(enthalpy_flow_k_kg_s: float, heat_w: float, volume_m3: float, gas_constant: float,
                       heat_capacity_ratio: float) -> float:
    """dp/dt [Pa/s] of a fixed node: (k R (sum of q T over its ports) + (k - 1) Q) / V.

    ``enthalpy_flow_k_kg_s`` is the enthalpy flowing in over c_p, sum q_j T_j [K kg/s];
    ``heat_w`` the heat from the wall [W]."""
    k = heat_capacity_ratio
    return (k * gas_constant * enthalpy_flow_k_kg_s + (k - 1.0) * heat_w) / volume_m3

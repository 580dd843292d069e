"""Pneumatic line between valve and chamber: a lumped model of the distributed line.

After Richer and Hurmuzlu (2000), the line delays a pressure wave by L/c and attenuates it with
friction. Here the tube is cut into ``n`` isothermal segments (gas at the wall temperature),
each a volume node followed by an inertial flow element:

.. math::

    \\dot p_i = \\frac{R T}{V_i}(q_{i-1} - q_i), \\qquad
    \\dot q_i = \\frac{A_t}{l}\\,(p_i - p_{i+1} - \\Delta p_f(q_i)),

which carries waves at the isothermal speed of sound :math:`c = \\sqrt{RT}` (delay L/c,
3.4 ms per metre at 293 K). The friction loss :math:`\\Delta p_f` is the larger of the
laminar (Hagen-Poiseuille, 32 mu l v / D^2) and turbulent (Blasius) laws.
"""

from __future__ import annotations

import math

from numba import njit


@njit(cache=True)
def friction_pressure_loss(mass_flow_kg_s: float, density_kg_m3: float, segment_length_m: float,
                           diameter_m: float, viscosity_pa_s: float) -> float:
    """Signed pressure loss [Pa] of one segment carrying ``mass_flow_kg_s``."""
    area = math.pi * diameter_m * diameter_m / 4.0
    v = mass_flow_kg_s / (density_kg_m3 * area)
    laminar = 32.0 * viscosity_pa_s * segment_length_m * v / (diameter_m * diameter_m)
    reynolds = density_kg_m3 * abs(v) * diameter_m / viscosity_pa_s
    if reynolds < 1.0:
        return laminar
    # Blasius: f = 0.316 Re^-0.25, dp = f (l/D) rho v|v| / 2
    turbulent = 0.158 * reynolds**-0.25 * segment_length_m / diameter_m * density_kg_m3 * v * abs(v)
    return laminar if abs(laminar) > abs(turbulent) else turbulent


def isothermal_wave_speed_m_per_s(gas_constant: float, temperature_k: float) -> float:
    """Speed of a pressure wave in the isothermal lumped line, sqrt(R T) [m/s]."""
    return math.sqrt(gas_constant * temperature_k)

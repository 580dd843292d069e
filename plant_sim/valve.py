"""Proportional 5/3 valve of the MPYE-5-1/8-HF class: area curve, leakage, spool, hysteresis.

The spool position ``s`` is expressed in volts (0..10 V, 5 V closed centre). Each valve has two
flow paths: supply -> port (charging, opens for ``s > 5 + dead band``) and port -> exhaust
(discharging, opens for ``s < 5 - dead band``). Across the closed centre both paths leak; the
leakage of a path fades as the spool moves toward the other path, so the net flow is strictly
monotone in ``s``.
"""

from __future__ import annotations

import math

from numba import njit

CENTRE_V = 5.0
FULL_SCALE_V = 10.0
LEAK_FADE_V = 0.1
"""Voltage over which a path's leakage fades by e when the spool moves toward the other path."""
LEAK_GONE_V = 3.7
"""Beyond this from the centre a faded leakage is below 1e-16 of the leak area, less than the
rounding of any flow beside it: taken as zero (and its exponential not computed)."""


@njit(cache=True, error_model='numpy', inline='always')
def opening_shape(fraction: float) -> float:
    """Area fraction of a port opened by ``fraction`` of its travel (slightly progressive)."""
    return fraction * (0.6 + 0.4 * fraction)


@njit(cache=True, error_model='numpy', inline='always')
def _faded(leak_area_m2: float, toward_v: float) -> float:
    """A path's leakage with the spool ``toward_v`` volts toward it from the centre (negative: away)."""
    if toward_v >= 0.0:
        return leak_area_m2
    if toward_v < -LEAK_GONE_V:
        return 0.0
    return leak_area_m2 * math.exp(toward_v / LEAK_FADE_V)


@njit(cache=True, error_model='numpy', inline='always')
def path_areas(spool_v: float, max_area_m2: float, leak_area_m2: float, dead_band_v: float) -> tuple[float, float]:
    """(charging area, discharging area) [m^2] at spool position ``spool_v`` [V]."""
    s = min(max(spool_v, 0.0), FULL_SCALE_V)
    travel = CENTRE_V - dead_band_v
    open_in = min(max((s - CENTRE_V - dead_band_v) / travel, 0.0), 1.0)
    open_out = min(max((CENTRE_V - dead_band_v - s) / travel, 0.0), 1.0)
    # leak * exp(min(0, s - 5) / fade) and its mirror; exp(0) = 1 is not called for
    leak_in, leak_out = _faded(leak_area_m2, s - CENTRE_V), _faded(leak_area_m2, CENTRE_V - s)
    return leak_in + max_area_m2 * opening_shape(open_in), leak_out + max_area_m2 * opening_shape(open_out)


@njit(cache=True, error_model='numpy', inline='always')
def spool_acceleration(spool_v: float, spool_rate_v_per_s: float, command_v: float,
                       natural_frequency_rad_s: float, damping_ratio: float) -> float:
    """Second-order spool: s'' = wn^2 (u - s) - 2 zeta wn s'  [V/s^2]."""
    wn = natural_frequency_rad_s
    return wn * wn * (command_v - spool_v) - 2.0 * damping_ratio * wn * spool_rate_v_per_s


@njit(cache=True, error_model='numpy', inline='always')
def spool_propagator(natural_frequency_rad_s: float, damping_ratio: float,
                     time_s: float) -> tuple[float, float, float, float]:
    """e^(A t) of the spool row-major, A = [[0, 1], [-wn^2, -2 zeta wn]]: the exact map of
    (s - u, s') over ``time_s`` under :func:`spool_acceleration` with the command u held.

    A's eigenvalues are mu +- d, mu = -zeta wn, d^2 = mu^2 - wn^2, so (Cayley-Hamilton)
    e^(A t) = e^(mu t) (C I + S (A - mu I)) with C = cosh(d t), S = sinh(d t)/d for d^2 > 0,
    C = cos(|d| t), S = sin(|d| t)/|d| for d^2 < 0 and C = 1, S = t at critical damping.
    """
    wn, t = natural_frequency_rad_s, time_s
    mu = -damping_ratio * wn
    d2 = mu * mu - wn * wn
    if d2 > 0.0:
        d = math.sqrt(d2)
        c, s = math.cosh(d * t), math.sinh(d * t) / d
    elif d2 < 0.0:
        d = math.sqrt(-d2)
        c, s = math.cos(d * t), math.sin(d * t) / d
    else:
        c, s = 1.0, t
    g = math.exp(mu * t)
    # A - mu I = [[-mu, 1], [-wn^2, -2 zeta wn - mu]]
    return g * (c - s * mu), g * s, -g * s * wn * wn, g * (c - s * (2.0 * damping_ratio * wn + mu))


@njit(cache=True, error_model='numpy', inline='always')
def spool_exact(spool_v: float, spool_rate_v_per_s: float, command_v: float, natural_frequency_rad_s: float,
                damping_ratio: float, time_s: float) -> tuple[float, float]:
    """(s, s') ``time_s`` later under :func:`spool_acceleration` with the command held: exact
    (:func:`spool_propagator`)."""
    return spool_after(spool_propagator(natural_frequency_rad_s, damping_ratio, time_s), spool_v,
                       spool_rate_v_per_s, command_v)


@njit(cache=True, error_model='numpy', inline='always')
def spool_after(m: tuple[float, float, float, float], spool_v: float, spool_rate_v_per_s: float,
                command_v: float) -> tuple[float, float]:
    """(s, s') after the propagator ``m`` of :func:`spool_propagator` with the command held."""
    e0 = spool_v - command_v
    return command_v + m[0] * e0 + m[1] * spool_rate_v_per_s, m[2] * e0 + m[3] * spool_rate_v_per_s


@njit(cache=True, error_model='numpy', inline='always')
def backlash(previous_output_v: float, command_v: float, width_v: float) -> float:
    """Hysteresis of width ``width_v`` on the command: the output moves only once the play is taken up."""
    half = 0.5 * width_v
    return min(max(previous_output_v, command_v - half), command_v + half)

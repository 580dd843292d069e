"""Motion profiles built once, at load: point-to-point moves with speed, acceleration and jerk limits, and tables.

Both come out as cubic segments, one row each: the segment's start time t0 and the motion there,
x0, v0, a0, with its constant jerk j, so that inside the segment (tau = t - t0)

    x = x0 + v0 tau + a0 tau^2 / 2 + j tau^3 / 6,   v = v0 + a0 tau + j tau^2 / 2,   a = a0 + j tau.

A move from rest to rest over a distance D with limits v_max, a_max, j_max is the seven-segment
jerk-limited profile (jerk +j, 0, -j while accelerating, a cruise, then the mirror image): its
acceleration phase lasts T_a = v / a + a / j with a = min(a_max, sqrt(v j)), covering v T_a / 2;
where D is too short for v_max the peak speed v < v_max is the one with D = v T_a(v) (found by
bisection, as T_a grows with v). A dwell after a move is a segment at rest. A table of positions
is a clamped cubic spline (scipy's ``CubicSpline``, zero velocity at both ends): continuous
velocity and acceleration, a constant jerk between two rows.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

SEGMENT_WIDTH = 5
"""Numbers a segment holds: t0, x0, v0, a0, jerk."""


@dataclass(frozen=True)
class Move:
    """One point-to-point move and the dwell after it."""

    target_m: float
    speed_m_per_s: float
    acceleration_m_per_s2: float
    dwell_s: float


def _acceleration_phase(speed: float, accel: float, jerk: float) -> tuple[float, float, float]:
    """(peak acceleration, jerk time, whole acceleration time) to reach ``speed`` from rest."""
    peak = min(accel, math.sqrt(speed * jerk))
    jerk_time = peak / jerk
    return peak, jerk_time, speed / peak + jerk_time


def move_segments(start_s: float, start_m: float, move: Move, jerk_m_per_s3: float) -> list[tuple[float, ...]]:
    """The segments (t0, x0, v0, a0, j) of one move from rest at ``start_m`` to rest at its target,
    then its dwell (module docstring)."""
    distance = move.target_m - start_m
    sign = 1.0 if distance >= 0 else -1.0
    length = abs(distance)
    speed = move.speed_m_per_s
    _, _, whole = _acceleration_phase(speed, move.acceleration_m_per_s2, jerk_m_per_s3)
    if length < speed * whole:  # too short to cruise at speed_m_per_s: the peak speed that covers it
        lo, hi = 0.0, speed
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            if mid * _acceleration_phase(mid, move.acceleration_m_per_s2, jerk_m_per_s3)[2] > length:
                hi = mid
            else:
                lo = mid
        speed = lo
    segments: list[tuple[float, ...]] = []
    t, x, v, a = start_s, start_m, 0.0, 0.0
    if length > 0.0 and speed > 0.0:
        peak, jerk_time, whole = _acceleration_phase(speed, move.acceleration_m_per_s2, jerk_m_per_s3)
        flat = whole - 2.0 * jerk_time  # at peak acceleration
        cruise = max(0.0, length / speed - whole)
        jerk = sign * peak / jerk_time
        for duration, j in ((jerk_time, jerk), (flat, 0.0), (jerk_time, -jerk), (cruise, 0.0),
                            (jerk_time, -jerk), (flat, 0.0), (jerk_time, jerk)):
            if duration <= 0.0:
                continue
            segments.append((t, x, v, a, j))
            x, v, a = (x + v * duration + a * duration**2 / 2 + j * duration**3 / 6,
                       v + a * duration + j * duration**2 / 2, a + j * duration)
            t += duration
    # at rest on the target (the rounding of the sums above is not the target's)
    segments.append((t, move.target_m, 0.0, 0.0, 0.0))
    return segments


def points_segments(start_s: float, start_m: float, moves: list[Move], jerk_m_per_s3: float) -> np.ndarray:
    """Rest at ``start_m`` until ``start_s``, then every move and its dwell: one row a segment."""
    rows: list[tuple[float, ...]] = [(-math.inf, start_m, 0.0, 0.0, 0.0)]
    t, x = start_s, start_m
    for move in moves:
        segments = move_segments(t, x, move, jerk_m_per_s3)
        rows += segments
        t, x = segments[-1][0] + move.dwell_s, move.target_m
    return np.array(rows)


def move_times(start_s: float, start_m: float, moves: list[Move], jerk_m_per_s3: float) -> list[tuple[float, float]]:
    """(start, stop) [s] of each move: where it leaves rest and where it is at rest on its target."""
    out = []
    t, x = start_s, start_m
    for move in moves:
        stop = move_segments(t, x, move, jerk_m_per_s3)[-1][0]
        out.append((t, stop))
        t, x = stop + move.dwell_s, move.target_m
    return out


def table_segments(times_s: np.ndarray, positions_m: np.ndarray) -> np.ndarray:
    """The clamped cubic spline through a table of positions, as segments (module docstring); held at
    the first row before it and at the last after it."""
    from scipy.interpolate import CubicSpline

    spline = CubicSpline(times_s, positions_m, bc_type='clamped')
    c = spline.c  # c[0] tau^3 + c[1] tau^2 + c[2] tau + c[3] on each interval
    rows = [(-math.inf, float(positions_m[0]), 0.0, 0.0, 0.0)]
    rows += [(float(times_s[i]), float(c[3, i]), float(c[2, i]), 2.0 * float(c[1, i]), 6.0 * float(c[0, i]))
             for i in range(len(times_s) - 1)]
    rows.append((float(times_s[-1]), float(positions_m[-1]), 0.0, 0.0, 0.0))
    return np.array(rows)

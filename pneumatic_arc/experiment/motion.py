"""Motion references (scenario ``motion:``): what valve A's controller is asked to do, period by period.

- ``none``: no motion; the carriage rests where it starts (an open loop vents chamber A);
- ``back_and_forth``: out by ``travel_m`` and back between start_s and end_s along
  x_d = x0 + travel (1 - cos(2 pi (t - start_s)/(end_s - start_s))) / 2, active in [start_s, end_s);
- ``points``: from rest at the start position, one move after the other from ``start_s``, each to
  its target with its speed and acceleration limits and the scenario's jerk limit, then its dwell
  (:mod:`pneumatic_arc.experiment.motion_profiles`); active from ``start_s`` on;
- ``sine``: x_d = offset + w(t) amplitude sin(2 pi f (t - start_s)) from ``start_s``, its envelope w
  rising from 0 to 1 over ``ramp_s`` as the quintic 10 u^3 - 15 u^4 + 6 u^5 (u = (t - start_s)/ramp_s),
  so position, velocity, acceleration and jerk start from rest without a step; active from ``start_s``;
- ``position_csv``: a table of positions (``time_s,position_m``) through a clamped cubic spline;
  active from its first row on;
- ``csv``: a table of valve A voltages (``time_s,voltage_v``), played as it is (linear
  interpolation, held at the ends): a reference for the open loop only.

A reference gives (x_d, v_d, a_d, jerk, active) at a time (:func:`sample`, compiled: the nodes,
the in-process loop and the preview call the same function) and, for a voltage table, the
voltage. The laws that turn it into valve A's command are in :mod:`pneumatic_arc.control`.

Software end positions: a position reference has ``min_position_m`` and ``max_position_m``
(optional; the stroke's ends by default) that no point of it may pass: the loader samples the
reference at every control period and refuses one that does (:func:`check_limits`), and valve A's
closed-loop controllers clamp what they are handed to them at run time and say so.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numba import njit

from pneumatic_arc.control import registry
from pneumatic_arc.experiment import motion_profiles
from pneumatic_arc.experiment.trajectories import TrajectoryError, read_table
from pneumatic_arc.interpolation import segment

if TYPE_CHECKING:
    from pneumatic_arc.experiment.scenario import Scenario

KIND_NONE, KIND_BACK_AND_FORTH, KIND_VOLTAGES, KIND_SEGMENTS, KIND_SINE = 0, 1, 2, 3, 4
_NO_TABLE = np.zeros(0)


@njit(cache=True, error_model='numpy')
def kinematics(start_s: float, end_s: float, travel_m: float, initial_position_m: float,
               t: float) -> tuple[float, float, float]:
    """(x_d [m], v_d [m/s], a_d [m/s^2]) of the out-and-back motion (module docstring)."""
    if t <= start_s or t >= end_s:
        return initial_position_m, 0.0, 0.0
    w = 2.0 * math.pi / (end_s - start_s)
    phase = w * (t - start_s)
    half = 0.5 * travel_m
    return (initial_position_m + half * (1.0 - math.cos(phase)), half * w * math.sin(phase),
            half * w * w * math.cos(phase))


@njit(cache=True, error_model='numpy')
def _segment_sample(times_s: np.ndarray, rows: np.ndarray, t: float) -> tuple[float, float, float, float]:
    """(x, v, a, jerk) of the cubic segments (``rows``: t0, x0, v0, a0, j a segment) at ``t``."""
    n = times_s.shape[0]
    i = n - 1 if t >= times_s[n - 1] else segment(times_s, t)
    j = 5 * i
    x0, v0, a0, jerk = rows[j + 1], rows[j + 2], rows[j + 3], rows[j + 4]
    if v0 == 0.0 and a0 == 0.0 and jerk == 0.0:
        return x0, 0.0, 0.0, 0.0  # at rest (the first segment starts at -inf)
    tau = t - rows[j]
    return (x0 + tau * (v0 + tau * (0.5 * a0 + tau * jerk / 6.0)), v0 + tau * (a0 + 0.5 * jerk * tau),
            a0 + jerk * tau, jerk)


@njit(cache=True, error_model='numpy')
def _sine_sample(c: np.ndarray, t: float) -> tuple[float, float, float, float]:
    """(x, v, a, jerk) of the sine with its quintic envelope (module docstring): c = offset,
    amplitude, frequency, start, ramp."""
    offset, amplitude, frequency, start, ramp = c[0], c[1], c[2], c[3], c[4]
    if t <= start:
        return offset, 0.0, 0.0, 0.0
    w = 2.0 * math.pi * frequency
    phase = w * (t - start)
    sn, cs = math.sin(phase), math.cos(phase)
    # s and its derivatives: A sin, A w cos, -A w^2 sin, -A w^3 cos
    s0, s1, s2, s3 = amplitude * sn, amplitude * w * cs, -amplitude * w * w * sn, -amplitude * w * w * w * cs
    if ramp > 0.0 and t - start < ramp:
        u = (t - start) / ramp
        e0 = u * u * u * (10.0 - 15.0 * u + 6.0 * u * u)
        e1 = 30.0 * u * u * (1.0 - u) * (1.0 - u) / ramp
        e2 = 60.0 * u * (1.0 - 3.0 * u + 2.0 * u * u) / (ramp * ramp)
        e3 = (60.0 - 360.0 * u + 360.0 * u * u) / (ramp * ramp * ramp)
    else:
        e0, e1, e2, e3 = 1.0, 0.0, 0.0, 0.0
    # the product's derivatives (Leibniz)
    return (offset + e0 * s0, e1 * s0 + e0 * s1, e2 * s0 + 2.0 * e1 * s1 + e0 * s2,
            e3 * s0 + 3.0 * e2 * s1 + 3.0 * e1 * s2 + e0 * s3)


@njit(cache=True, error_model='numpy')
def sample(kind: int, c: np.ndarray, times_s: np.ndarray, values: np.ndarray,
           t: float) -> tuple[float, float, float, float, bool]:
    """(x_d [m], v_d [m/s], a_d [m/s^2], jerk [m/s^3], active) at time t (module docstring): NaN
    where the reference defines no position (``none``, a voltage table), inactive there."""
    if kind == KIND_SEGMENTS:
        x_d, v_d, a_d, j_d = _segment_sample(times_s, values, t)
        return x_d, v_d, a_d, j_d, t >= c[0]
    if kind == KIND_SINE:
        x_d, v_d, a_d, j_d = _sine_sample(c, t)
        return x_d, v_d, a_d, j_d, t >= c[3]
    if kind == KIND_BACK_AND_FORTH:
        start, end = c[0], c[1]
        x_d, v_d, a_d = kinematics(start, end, c[2], c[3], t)
        w = 2.0 * math.pi / (end - start)
        inside = not (t < start or t >= end)
        jerk = -0.5 * c[2] * w * w * w * math.sin(w * (t - start)) if start < t < end else 0.0
        return x_d, v_d, a_d, jerk, inside
    return math.nan, math.nan, math.nan, math.nan, False


@njit(cache=True, error_model='numpy')
def sample_motion(kind: int, c: np.ndarray, times_s: np.ndarray, values: np.ndarray, first_step: int, points: int,
                  period_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(x_d, v_d, a_d, jerk) of :func:`sample` at t = (first_step + i) period_s for i < points."""
    out = np.empty((4, points))
    for i in range(points):
        x, v, a, j, _ = sample(kind, c, times_s, values, (first_step + i) * period_s)
        out[0, i], out[1, i], out[2, i], out[3, i] = x, v, a, j
    return out[0], out[1], out[2], out[3]


@njit(cache=True, error_model='numpy')
def sample_positions(kind: int, c: np.ndarray, times_s: np.ndarray, values: np.ndarray, first_step: int,
                     points: int, period_s: float) -> np.ndarray:
    """x_d [m] of :func:`sample` at t = (first_step + i) period_s for i < points (one compiled loop)."""
    x = np.empty(points)
    for i in range(points):
        x[i] = sample(kind, c, times_s, values, (first_step + i) * period_s)[0]
    return x


@dataclass(frozen=True)
class MotionReference:
    """One scenario's motion reference: its kind, its numbers and, for a table, the table; the
    software end positions [m] and, for moves, when each starts and stops."""

    kind: int
    constants: np.ndarray
    times_s: np.ndarray = field(default_factory=lambda: _NO_TABLE)
    values: np.ndarray = field(default_factory=lambda: _NO_TABLE)
    limits_m: tuple[float, float] = (-math.inf, math.inf)
    moves: tuple[tuple[float, float], ...] = ()
    """(start, stop) [s] of each point-to-point move: where it leaves rest and where it comes to rest."""

    def sample(self, t: float) -> tuple[float, float, float, float, bool]:
        """(x_d, v_d, a_d, jerk, active) at time ``t`` (:func:`sample`)."""
        return sample(self.kind, self.constants, self.times_s, self.values, float(t))

    def voltage(self, t: float) -> float:
        """Valve A's voltage of a voltage table at ``t`` [V]; NaN for every other kind."""
        if self.kind != KIND_VOLTAGES:
            return math.nan
        return float(np.interp(t, self.times_s, self.values))

    def voltages(self, times_s: np.ndarray) -> np.ndarray:
        """:meth:`voltage` at each of ``times_s`` (the compiled loop's table, one value a period)."""
        return np.array([self.voltage(t) for t in times_s.tolist()])

    def desired_position(self, t: float) -> float | None:
        """x_d(t) [m], or None where the reference defines none."""
        x_d = self.sample(t)[0]
        return None if math.isnan(x_d) else x_d

    def desired_positions(self, first_step: int, points: int, period_s: float) -> np.ndarray:
        """x_d [m] at t = (first_step + i) period_s for i < points; NaN where the reference defines none."""
        return sample_positions(self.kind, self.constants, self.times_s, self.values, first_step, points, period_s)

    def desired_motion(self, first_step: int, points: int,
                       period_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(x_d, v_d, a_d, jerk) at t = (first_step + i) period_s for i < points (one compiled loop)."""
        return sample_motion(self.kind, self.constants, self.times_s, self.values, first_step, points, period_s)


def segments_reference(rows: np.ndarray, active_from_s: float, limits_m: tuple[float, float],
                       moves: tuple[tuple[float, float], ...] = ()) -> MotionReference:
    """Cubic segments (:mod:`~pneumatic_arc.experiment.motion_profiles`), active from ``active_from_s``."""
    return MotionReference(KIND_SEGMENTS, np.array([active_from_s, 0.0, 0.0, 0.0]), np.ascontiguousarray(rows[:, 0]),
                           np.ascontiguousarray(rows.ravel()), limits_m, moves)


def sine(offset_m: float, amplitude_m: float, frequency_hz: float, start_s: float, ramp_s: float,
         limits_m: tuple[float, float] = (-math.inf, math.inf)) -> MotionReference:
    """The sine of the module docstring."""
    return MotionReference(KIND_SINE, np.array([offset_m, amplitude_m, frequency_hz, start_s, ramp_s]),
                           limits_m=limits_m)


def no_motion() -> MotionReference:
    """The ``none`` reference."""
    return MotionReference(KIND_NONE, np.zeros(4))


def back_and_forth(start_s: float, end_s: float, travel_m: float, initial_position_m: float) -> MotionReference:
    """Out and back once by ``travel_m`` between ``start_s`` and ``end_s`` from ``initial_position_m``."""
    return MotionReference(KIND_BACK_AND_FORTH, np.array([start_s, end_s, travel_m, initial_position_m]))


def voltage_table(times_s: np.ndarray, voltages_v: np.ndarray) -> MotionReference:
    """Valve A voltages played from a table."""
    return MotionReference(KIND_VOLTAGES, np.zeros(4), np.asarray(times_s, dtype=float),
                           np.asarray(voltages_v, dtype=float))


def make_motion(scenario: Scenario) -> MotionReference:
    """The scenario's motion reference (a table read relative to the scenario file)."""
    from pneumatic_arc.experiment.scenario import ScenarioError

    spec = scenario.motion_spec
    kind = spec['type']
    limits = (float(spec.get('min_position_m', 0.0)), float(spec.get('max_position_m', scenario.plant.stroke_m)))
    x0 = scenario.plant.initial_position_m
    if kind == 'none':
        return no_motion()
    if kind == 'back_and_forth':
        m = back_and_forth(float(spec['start_s']), float(spec['end_s']), float(spec['travel_m']), x0)
        return MotionReference(m.kind, m.constants, limits_m=limits)
    if kind == 'points':
        moves = [motion_profiles.Move(**{k: float(v) for k, v in move.items()}) for move in spec['moves']]
        start, jerk = float(spec['start_s']), float(spec['jerk_m_per_s3'])
        rows = motion_profiles.points_segments(start, x0, moves, jerk)
        return segments_reference(rows, start, limits, tuple(motion_profiles.move_times(start, x0, moves, jerk)))
    if kind == 'sine':
        return sine(float(spec['offset_m']), float(spec['amplitude_m']), float(spec['frequency_hz']),
                    float(spec['start_s']), float(spec['ramp_s']), limits)
    if kind == 'position_csv':
        try:
            times, positions = read_table(Path(scenario.path).parent / spec['path'], ('time_s', 'position_m'),
                                          lo=limits[0], hi=limits[1])
        except TrajectoryError as exc:
            msg = f'{scenario.path}: motion.path: {exc}'
            raise ScenarioError(msg) from None
        return segments_reference(motion_profiles.table_segments(times, positions), float(times[0]), limits)
    try:
        times, volts = read_table(Path(scenario.path).parent / spec['path'], ('time_s', 'voltage_v'), lo=0.0, hi=10.0)
    except TrajectoryError as exc:
        msg = f'{scenario.path}: motion.path: {exc}'
        raise ScenarioError(msg) from None
    return voltage_table(times, volts)


OPEN_LOOP_TYPES = ('none', 'back_and_forth', 'csv')
"""Motion types the open loop plays: rest, the out-and-back it feeds forward, a table of voltages."""
POSITION_TYPES = ('none', 'back_and_forth', 'points', 'sine', 'position_csv')
"""Motion types a closed-loop controller of valve A tracks: every position reference."""


def check_controller(scenario: Scenario, motion: str) -> None:
    """ScenarioError unless valve A's controller ``motion`` follows the scenario's motion type: the
    open loop plays :data:`OPEN_LOOP_TYPES`, a closed-loop controller tracks :data:`POSITION_TYPES`."""
    from pneumatic_arc.experiment.scenario import ScenarioError

    kind = scenario.motion_spec['type']
    closed = [name for name in registry.names('a') if registry.spec(name, 'a').closed_loop_motion]
    if registry.spec(motion, 'a').closed_loop_motion:
        if kind not in POSITION_TYPES:
            msg = (f'{scenario.path}: motion type {kind} is a table of valve A voltages, which only the open loop '
                   f"plays; {motion} tracks a position (motion type {', '.join(POSITION_TYPES)}).")
            raise ScenarioError(msg)
    elif kind not in OPEN_LOOP_TYPES:
        msg = (f'{scenario.path}: motion type {kind} is a position reference, which only a closed-loop controller of '
               f"valve A follows ({' or '.join(closed)}); {motion} plays motion type "
               f"{', '.join(OPEN_LOOP_TYPES)}.")
        raise ScenarioError(msg)


def check_limits(reference: MotionReference, steps: int, period_s: float) -> tuple[int, float] | None:
    """The first period whose x_d passes the software end positions and that x_d, or None: the
    reference sampled at every control period, as the controllers will see it."""
    if reference.kind in (KIND_NONE, KIND_VOLTAGES):
        return None
    lo, hi = reference.limits_m
    # x_d holds still outside the motion's window: period 0 and the window's periods (and the one after) say it all
    window = motion_window(reference, steps * period_s)
    begin, end = (0, steps) if window is None else (int(window[0] / period_s), int(window[1] / period_s) + 2)
    spans = [(0, 1), (max(begin, 0), min(end, steps)), (steps - 1, steps)]
    for span_first, span_end in spans:
        for first in range(span_first, span_end, LIMIT_CHECK_BLOCK):  # in blocks: bounded memory however long
            x = reference.desired_positions(first, min(LIMIT_CHECK_BLOCK, span_end - first), period_s)
            outside = np.nonzero((x < lo) | (x > hi))[0]
            if len(outside):
                return first + int(outside[0]), float(x[outside[0]])
    return None


LIMIT_CHECK_BLOCK = 1 << 18
"""Periods of x_d :func:`check_limits` samples at once (2 MiB of float64)."""


def motion_window(reference: MotionReference, duration_s: float) -> tuple[float, float] | None:
    """(start, end) [s] of the motion: the moves' first start to the last one's stop; a sine or a
    table from where it starts to the run's end; out and back its interval."""
    if reference.moves:
        return reference.moves[0][0], reference.moves[-1][1]
    if reference.kind == KIND_SINE:
        return float(reference.constants[3]), duration_s
    if reference.kind == KIND_SEGMENTS:
        return float(reference.constants[0]), min(duration_s, float(reference.times_s[-1]))
    if reference.kind == KIND_BACK_AND_FORTH:
        return float(reference.constants[0]), float(reference.constants[1])
    return None

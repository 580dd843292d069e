"""Motion references (scenario ``motion:``): what valve A's controller is asked to do, period by period.

- ``none``: no motion; the carriage rests where it starts (an open loop vents chamber A);
- ``back_and_forth``: out by ``travel_m`` and back between start_s and end_s along
  x_d = x0 + travel (1 - cos(2 pi (t - start_s)/(end_s - start_s))) / 2, active in [start_s, end_s);
- ``csv``: a table of valve A voltages (``time_s,voltage_v``), played as it is (linear
  interpolation, held at the ends): a reference for the open loop only.

A reference gives (x_d, v_d, a_d, jerk, active) at a time (:func:`sample`, compiled: the nodes,
the in-process loop and the preview call the same function) and, for a voltage table, the
voltage. The laws that turn it into valve A's command are in :mod:`pneumatic_arc.control`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numba import njit

from pneumatic_arc.experiment.trajectories import TrajectoryError, read_table

if TYPE_CHECKING:
    from pneumatic_arc.experiment.scenario import Scenario

KIND_NONE, KIND_BACK_AND_FORTH, KIND_VOLTAGES = 0, 1, 2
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
def sample(kind: int, c: np.ndarray, times_s: np.ndarray, values: np.ndarray,
           t: float) -> tuple[float, float, float, float, bool]:
    """(x_d [m], v_d [m/s], a_d [m/s^2], jerk [m/s^3], active) at time t (module docstring): NaN
    where the reference defines no position (``none``, a voltage table), inactive there."""
    if kind == KIND_BACK_AND_FORTH:
        start, end = c[0], c[1]
        x_d, v_d, a_d = kinematics(start, end, c[2], c[3], t)
        w = 2.0 * math.pi / (end - start)
        inside = not (t < start or t >= end)
        jerk = -0.5 * c[2] * w * w * w * math.sin(w * (t - start)) if start < t < end else 0.0
        return x_d, v_d, a_d, jerk, inside
    return math.nan, math.nan, math.nan, math.nan, False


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
    """One scenario's motion reference: its kind, its numbers and, for a table, the table."""

    kind: int
    constants: np.ndarray
    times_s: np.ndarray = field(default_factory=lambda: _NO_TABLE)
    values: np.ndarray = field(default_factory=lambda: _NO_TABLE)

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
    if spec['type'] == 'none':
        return no_motion()
    if spec['type'] == 'back_and_forth':
        return back_and_forth(float(spec['start_s']), float(spec['end_s']), float(spec['travel_m']),
                              scenario.plant.initial_position_m)
    try:
        times, volts = read_table(Path(scenario.path).parent / spec['path'], ('time_s', 'voltage_v'), lo=0.0, hi=10.0)
    except TrajectoryError as exc:
        msg = f'{scenario.path}: motion.path: {exc}'
        raise ScenarioError(msg) from None
    return voltage_table(times, volts)

"""Desired chamber B pressure trajectories p_bd(t) and their rates (scenario ``reference:``).

- step, through desired-trajectory generation: the step filtered by a critically damped
  second-order system of natural frequency w = 2 pi bandwidth_hz, in closed form
  p = p0 + dp (1 - (1 + w t') e^{-w t'}), dp/dt = dp w^2 t' e^{-w t'}, t' = t - time_s >= 0;
- sine: offset + amplitude sin(2 pi f (t - start_s)) from start_s, the offset before;
- csv: linear interpolation of (time_s, pressure_pa), the rate the slope of each segment;
- constant: pressure_pa throughout;
- stiffness: not a pressure but the cylinder's pneumatic stiffness k_d(t), a smooth step from
  ``initial_n_per_m`` to ``final_n_per_m`` as the pressure step above; chamber B's pressure that
  gives it is worked out each period from chamber A's pressure and the carriage's position
  (:mod:`pneumatic_arc.control.stiffness`), so :func:`sample` returns (k_d, dk_d/dt) for it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numba import njit

from pneumatic_arc.interpolation import segment
from pneumatic_arc.tables import TableError, read_columns_csv


class TrajectoryError(ValueError):
    """A trajectory file or specification a user supplied is unusable."""


@dataclass(frozen=True)
class StepReference:
    """Smooth step by desired-trajectory generation."""

    initial_pa: float
    final_pa: float
    time_s: float
    bandwidth_hz: float

    def sample(self, t: float) -> tuple[float, float]:
        """(p_bd [Pa], dp_bd/dt [Pa/s]) at time t."""
        return sample(KIND_STEP, self.constants(), _NO_TABLE, _NO_TABLE, float(t))

    def constants(self) -> np.ndarray:
        """The four numbers of :func:`sample`."""
        return np.array([self.initial_pa, self.final_pa, self.time_s, self.bandwidth_hz])


@dataclass(frozen=True)
class SineReference:
    """Sinusoid from start_s, held at the offset before."""

    offset_pa: float
    amplitude_pa: float
    frequency_hz: float
    start_s: float

    def sample(self, t: float) -> tuple[float, float]:
        """(p_bd [Pa], dp_bd/dt [Pa/s]) at time t."""
        return sample(KIND_SINE, self.constants(), _NO_TABLE, _NO_TABLE, float(t))

    def constants(self) -> np.ndarray:
        """The four numbers of :func:`sample`."""
        return np.array([self.offset_pa, self.amplitude_pa, self.frequency_hz, self.start_s])


@dataclass(frozen=True)
class CsvReference:
    """Piecewise-linear trajectory from a table (held at its ends)."""

    time_s: np.ndarray
    pressure_pa: np.ndarray

    def sample(self, t: float) -> tuple[float, float]:
        """(p_bd [Pa], dp_bd/dt [Pa/s]) at time t."""
        return sample(KIND_CSV, _NO_TABLE, self.time_s, self.pressure_pa, float(t))

    def constants(self) -> np.ndarray:
        """None: the table is the trajectory."""
        return _NO_TABLE


@dataclass(frozen=True)
class ConstantReference:
    """One pressure throughout."""

    pressure_pa: float

    def sample(self, t: float) -> tuple[float, float]:
        """(p_bd [Pa], dp_bd/dt [Pa/s]) at time t."""
        return sample(KIND_CONSTANT, self.constants(), _NO_TABLE, _NO_TABLE, float(t))

    def constants(self) -> np.ndarray:
        """The one number of :func:`sample`."""
        return np.array([self.pressure_pa])


@dataclass(frozen=True)
class StiffnessReference:
    """A smooth step of the pneumatic stiffness (module docstring), with its polytropic index n."""

    initial_n_per_m: float
    final_n_per_m: float
    time_s: float
    bandwidth_hz: float
    polytropic_index: float
    difference_time_constant_s: float
    """tau_d of the pressure difference the stiffness's pressure is worked out from
    (:mod:`pneumatic_arc.control.stiffness`)."""

    def sample(self, t: float) -> tuple[float, float]:
        """(k_d [N/m], dk_d/dt [N/(m s)]) at time t."""
        return sample(KIND_STIFFNESS, self.constants(), _NO_TABLE, _NO_TABLE, float(t))

    def constants(self) -> np.ndarray:
        """The step's four numbers, n and tau_d."""
        return np.array([self.initial_n_per_m, self.final_n_per_m, self.time_s, self.bandwidth_hz,
                         self.polytropic_index, self.difference_time_constant_s])


Reference = StepReference | SineReference | CsvReference | ConstantReference | StiffnessReference
KIND_STEP, KIND_SINE, KIND_CSV, KIND_CONSTANT, KIND_STIFFNESS = 0, 1, 2, 3, 4
_NO_TABLE = np.zeros(0)


def kind_of(reference: Reference) -> int:
    """The code :func:`sample` takes for ``reference``'s type."""
    if isinstance(reference, StepReference):
        return KIND_STEP
    if isinstance(reference, StiffnessReference):
        return KIND_STIFFNESS
    if isinstance(reference, SineReference):
        return KIND_SINE
    return KIND_CONSTANT if isinstance(reference, ConstantReference) else KIND_CSV


@njit(cache=True, error_model='numpy')
def sample(kind: int, c: np.ndarray, times_s: np.ndarray, pressures_pa: np.ndarray, t: float) -> tuple[float, float]:
    """(p_bd [Pa], dp_bd/dt [Pa/s]) at time t of a step (c: initial, final, time, bandwidth), a
    sine (c: offset, amplitude, frequency, start), a constant (c: the pressure) or a table (module docstring)."""
    if kind == KIND_CONSTANT:
        return c[0], 0.0
    if kind in (KIND_STEP, KIND_STIFFNESS):
        initial, final, time_s, bandwidth = c[0], c[1], c[2], c[3]
        tau = t - time_s
        if tau <= 0.0:
            return initial, 0.0
        w = 2.0 * math.pi * bandwidth
        decay = math.exp(-w * tau)
        delta = final - initial
        return initial + delta * (1.0 - (1.0 + w * tau) * decay), delta * w * w * tau * decay
    if kind == KIND_SINE:
        offset, amplitude, frequency, start = c[0], c[1], c[2], c[3]
        if t < start:
            return offset, 0.0
        w = 2.0 * math.pi * frequency
        phase = w * (t - start)
        return offset + amplitude * math.sin(phase), amplitude * w * math.cos(phase)
    ts, ps = times_s, pressures_pa
    last = ts.shape[0] - 1
    if t <= ts[0]:
        return ps[0], 0.0
    if t >= ts[last]:
        return ps[last], 0.0
    lo = segment(ts, t)
    slope = (ps[lo + 1] - ps[lo]) / (ts[lo + 1] - ts[lo])
    return ps[lo] + slope * (t - ts[lo]), slope


@njit(cache=True, error_model='numpy')
def sample_periods(kind: int, c: np.ndarray, times_s: np.ndarray, pressures_pa: np.ndarray, first_step: int,
                   points: int, period_s: float) -> tuple[np.ndarray, np.ndarray]:
    """(p_bd [Pa], dp_bd/dt [Pa/s]) at t = (first_step + i) period_s for i < points: :func:`sample` at
    each, in one compiled loop (a whole preview of 500 points, the motion's positions too, 0.05 ms here
    against 1.7 ms sampled point by point from Python)."""
    p = np.empty(points)
    dp = np.empty(points)
    for i in range(points):
        p[i], dp[i] = sample(kind, c, times_s, pressures_pa, (first_step + i) * period_s)
    return p, dp


def tables(reference: Reference) -> tuple[np.ndarray, np.ndarray]:
    """The (times [s], pressures [Pa]) :func:`sample` takes for ``reference``: a table's, else empty."""
    if isinstance(reference, CsvReference):
        return reference.time_s, reference.pressure_pa
    return _NO_TABLE, _NO_TABLE


def sample_reference(reference: Reference, first_step: int, points: int,
                     period_s: float) -> tuple[np.ndarray, np.ndarray]:
    """:func:`sample_periods` of ``reference``."""
    return sample_periods(kind_of(reference), reference.constants(), *tables(reference), first_step, points, period_s)


def read_table(path: Path, columns: tuple[str, str], *, lo: float, hi: float) -> tuple[np.ndarray, np.ndarray]:
    """Two named numeric columns of a CSV file with a header; times strictly increasing, values in [lo, hi]."""
    if not path.exists():
        msg = f'{path} does not exist.'
        raise TrajectoryError(msg)
    try:
        data = read_columns_csv(path, columns, row_hint=f'two finite numbers, {columns[1]} within [{lo:g}, {hi:g}]',
                                row_ok=lambda row: lo <= row[1] <= hi)
    except TableError as exc:
        raise TrajectoryError(str(exc)) from None
    if len(data) < 2:
        msg = f'{path} needs at least two rows of data.'
        raise TrajectoryError(msg)
    if np.any(np.diff(data[:, 0]) <= 0):
        msg = f'{path}: {columns[0]} must increase strictly from row to row.'
        raise TrajectoryError(msg)
    return data[:, 0].copy(), data[:, 1].copy()

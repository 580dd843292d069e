"""Desired chamber B pressure trajectories p_bd(t) and their rates (scenario ``reference:``).

- step, through desired-trajectory generation: the step filtered by a critically damped
  second-order system of natural frequency w = 2 pi bandwidth_hz, in closed form
  p = p0 + dp (1 - (1 + w t') e^{-w t'}), dp/dt = dp w^2 t' e^{-w t'}, t' = t - time_s >= 0;
- sine: offset + amplitude sin(2 pi f (t - start_s)) from start_s, the offset before;
- csv: linear interpolation of (time_s, pressure_pa), the rate the slope of each segment.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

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
        tau = t - self.time_s
        if tau <= 0.0:
            return self.initial_pa, 0.0
        w = 2.0 * math.pi * self.bandwidth_hz
        decay = math.exp(-w * tau)
        delta = self.final_pa - self.initial_pa
        return self.initial_pa + delta * (1.0 - (1.0 + w * tau) * decay), delta * w * w * tau * decay


@dataclass(frozen=True)
class SineReference:
    """Sinusoid from start_s, held at the offset before."""

    offset_pa: float
    amplitude_pa: float
    frequency_hz: float
    start_s: float

    def sample(self, t: float) -> tuple[float, float]:
        """(p_bd [Pa], dp_bd/dt [Pa/s]) at time t."""
        if t < self.start_s:
            return self.offset_pa, 0.0
        w = 2.0 * math.pi * self.frequency_hz
        phase = w * (t - self.start_s)
        return self.offset_pa + self.amplitude_pa * math.sin(phase), self.amplitude_pa * w * math.cos(phase)


@dataclass(frozen=True)
class CsvReference:
    """Piecewise-linear trajectory from a table (held at its ends)."""

    time_s: np.ndarray
    pressure_pa: np.ndarray

    def sample(self, t: float) -> tuple[float, float]:
        """(p_bd [Pa], dp_bd/dt [Pa/s]) at time t."""
        ts, ps = self.time_s, self.pressure_pa
        p = float(np.interp(t, ts, ps))
        if t <= ts[0] or t >= ts[-1]:
            return p, 0.0
        i = int(np.searchsorted(ts, t, side='right')) - 1
        return p, float((ps[i + 1] - ps[i]) / (ts[i + 1] - ts[i]))


Reference = StepReference | SineReference | CsvReference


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

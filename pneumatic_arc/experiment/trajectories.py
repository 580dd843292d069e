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
    try:
        lines = path.read_text().strip().splitlines()
    except FileNotFoundError:
        msg = f'{path} does not exist.'
        raise TrajectoryError(msg) from None
    except (OSError, UnicodeDecodeError) as exc:
        msg = f'{path} cannot be read: {exc}'
        raise TrajectoryError(msg) from None
    if not lines:
        msg = f'{path} is empty; it needs a header "{",".join(columns)}" and at least two rows.'
        raise TrajectoryError(msg)
    header = [h.strip() for h in lines[0].split(',')]
    if header[:2] != list(columns):
        msg = f'{path}: the header must be "{",".join(columns)}", not "{lines[0].strip()}".'
        raise TrajectoryError(msg)
    rows = []
    for number, line in enumerate(lines[1:], start=2):
        cells = line.split(',')
        try:
            rows.append((float(cells[0]), float(cells[1])))
        except (ValueError, IndexError):
            msg = f'{path}, line {number}: expected two numbers, got "{line.strip()}".'
            raise TrajectoryError(msg) from None
    if len(rows) < 2:
        msg = f'{path} needs at least two rows of data.'
        raise TrajectoryError(msg)
    data = np.array(rows)
    if not np.all(np.isfinite(data)):
        msg = f'{path} contains a NaN or infinite value.'
        raise TrajectoryError(msg)
    if np.any(np.diff(data[:, 0]) <= 0):
        msg = f'{path}: {columns[0]} must increase strictly from row to row.'
        raise TrajectoryError(msg)
    if np.any(data[:, 1] < lo) or np.any(data[:, 1] > hi):
        msg = f'{path}: {columns[1]} must lie within [{lo:g}, {hi:g}].'
        raise TrajectoryError(msg)
    return data[:, 0].copy(), data[:, 1].copy()

"""The off-line fitted effective throttling area A_e(u) per flow path (seed Fig. 2).

A map is a voltage grid with one area per grid point for each path: the charging area rises
with u, the discharging area falls. Both are kept *strictly* monotone (leakage included), so
the net virtual flow q_m(u) = c_in A_in(u) - c_out A_out(u) is strictly increasing and Step 3's
inverse exists even across the closed centre, where the valve sits when pressure is held.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np
from numba import njit

from pneumatic_arc.bounds import MAX_YAML_BYTES, InputBoundError, load_yaml, read_text, read_yaml
from pneumatic_arc.interpolation import segment

MIN_RELATIVE_STEP = 1e-4
"""Smallest rise between grid points, relative to the path's leakage area, that keeps it strict."""


class AreaMapError(ValueError):
    """A map file is missing, malformed or not monotone."""


def isotonic_increasing(values: np.ndarray) -> np.ndarray:
    """Least-squares non-decreasing fit (pool adjacent violators)."""
    blocks: list[list[float]] = []  # [mean, weight]
    for v in values:
        blocks.append([float(v), 1.0])
        while len(blocks) > 1 and blocks[-2][0] > blocks[-1][0]:
            m2, w2 = blocks.pop()
            m1, w1 = blocks.pop()
            blocks.append([(m1 * w1 + m2 * w2) / (w1 + w2), w1 + w2])
    out: list[float] = []
    for mean, weight in blocks:
        out.extend([mean] * int(weight))
    return np.asarray(out)


def strictly_increasing(values: np.ndarray, min_step: float) -> np.ndarray:
    """Isotonic fit, then every step raised to at least ``min_step``."""
    fitted = np.maximum(isotonic_increasing(values), 0.0)
    out = fitted.copy()
    for i in range(1, len(out)):
        out[i] = max(out[i], out[i - 1] + min_step)
    return out


@dataclass(frozen=True)
class AreaMap:
    """A_e(u) for the charging and discharging path on a common voltage grid [V] -> [m^2]."""

    voltage_v: np.ndarray
    charging_area_m2: np.ndarray
    discharging_area_m2: np.ndarray
    source: str = ''

    def __post_init__(self) -> None:
        u, a_in, a_out = self.voltage_v, self.charging_area_m2, self.discharging_area_m2
        if not (u.shape == a_in.shape == a_out.shape) or u.ndim != 1 or len(u) < 2:
            msg = f'area map {self.source}: voltage and area lists must be 1-D, of equal length >= 2.'
            raise AreaMapError(msg)
        if np.any(np.diff(u) <= 0) or np.any(np.diff(a_in) <= 0) or np.any(np.diff(a_out) >= 0):
            msg = (f'area map {self.source}: voltages must rise, charging areas rise strictly and '
                   'discharging areas fall strictly; refit it with `pneumatic-arc identify-valve`.')
            raise AreaMapError(msg)
        if np.any(a_in < 0) or np.any(a_out < 0):
            msg = f'area map {self.source}: areas must not be negative.'
            raise AreaMapError(msg)

    @cached_property
    def grid(self) -> np.ndarray:
        """The three columns (voltage, charging, discharging) as one contiguous array, for the
        compiled look-ups :func:`grid_areas` and :func:`grid_invert`."""
        return np.ascontiguousarray(np.vstack([self.voltage_v, self.charging_area_m2, self.discharging_area_m2]),
                                    dtype=np.float64)

    def areas(self, voltage_v: float) -> tuple[float, float]:
        """(A_in, A_out) [m^2] at ``voltage_v``, interpolated linearly (held constant beyond the grid)."""
        return grid_areas(self.grid, float(voltage_v))

    def invert(self, desired_flow_kg_s: float, charging_gain: float, discharging_gain: float) -> tuple[float, bool]:
        """Step 3: the voltage whose net flow is ``desired_flow_kg_s``; (u, saturated) (:func:`grid_invert`)."""
        return grid_invert(self.grid, float(desired_flow_kg_s), float(charging_gain), float(discharging_gain))

    # --- files ---------------------------------------------------------------------------
    def save(self, path: Path, header: str, *, spool_play_v: float | None = None) -> None:
        """Write the map as YAML with a comment header saying where it came from, and the spool's
        measured play if there is one (the controllers take it as ``valve_hysteresis_v``)."""
        lines = [f'# {line}' for line in header.splitlines()]
        if spool_play_v is not None:
            lines.append(f'spool_play_v: {spool_play_v:.4f}  # [V] measured: valve_hysteresis_v of both controllers')
        lines.append('voltage_v: [' + ', '.join(f'{v:.4f}' for v in self.voltage_v) + ']')
        lines.append('charging_area_m2: [' + ', '.join(f'{a:.6e}' for a in self.charging_area_m2) + ']')
        lines.append('discharging_area_m2: [' + ', '.join(f'{a:.6e}' for a in self.discharging_area_m2) + ']')
        path.write_text('\n'.join(lines) + '\n')

    @classmethod
    def load(cls, path: Path) -> AreaMap:
        """Read a map written by :meth:`save` (parsed once a process while the file stays the same:
        a sweep's runs would otherwise spend 47 ms each in the YAML parser)."""
        try:
            stat = path.stat()
        except FileNotFoundError:
            msg = f'area map {path} does not exist; create it with `pneumatic-arc identify-valve`.'
            raise AreaMapError(msg) from None
        return _load(str(path), stat.st_mtime_ns, stat.st_size)

    @classmethod
    def parse(cls, text: str, source: str) -> AreaMap:
        """A map from the text of a map file (``source`` names it in errors)."""
        try:
            data = load_yaml(text, f'area map {source}')
        except InputBoundError as exc:
            raise AreaMapError(str(exc)) from None
        except Exception as exc:  # ruamel raises many types for bad YAML
            msg = f'area map {source} is not valid YAML: {exc}'
            raise AreaMapError(msg) from None
        keys = ('voltage_v', 'charging_area_m2', 'discharging_area_m2')
        if not isinstance(data, dict) or any(k not in data for k in keys):
            msg = f'area map {source} must have the keys {", ".join(keys)}.'
            raise AreaMapError(msg)
        arrays = [np.asarray(data[k], dtype=float) for k in keys]
        return cls(arrays[0], arrays[1], arrays[2], source=source)


def measured_play_v(path: Path) -> float | None:
    """The spool's play [V] identify-valve measured and wrote into the map file, None if it has none."""
    data = read_yaml(path, 'an area map')
    value = data.get('spool_play_v') if isinstance(data, dict) else None
    return None if value is None else float(value)


@njit(cache=True, error_model='numpy')
def grid_areas(grid: np.ndarray, voltage_v: float) -> tuple[float, float]:
    """(A_in, A_out) [m^2] at ``voltage_v`` on a map's :attr:`AreaMap.grid`, linear between its
    points and held constant beyond them."""
    u, a_in, a_out = grid[0], grid[1], grid[2]
    last = u.shape[0] - 1
    if not voltage_v > u[0]:  # also NaN, like np.interp's left end
        return a_in[0], a_out[0]
    if voltage_v >= u[last]:
        return a_in[last], a_out[last]
    i = segment(u, voltage_v)
    w = (voltage_v - u[i]) / (u[i + 1] - u[i])
    return a_in[i] + w * (a_in[i + 1] - a_in[i]), a_out[i] + w * (a_out[i + 1] - a_out[i])


@njit(cache=True, error_model='numpy')
def grid_invert(grid: np.ndarray, desired_flow_kg_s: float, charging_gain: float,
                discharging_gain: float) -> tuple[float, bool]:
    """Step 3: the voltage whose net flow c_in A_in(u) - c_out A_out(u) is ``desired_flow_kg_s``.

    q_m(u) is piecewise linear on the grid and strictly increasing when either gain is positive,
    so the inverse is exact; outside [q_m(0), q_m(10)] the end voltage is returned and
    ``saturated`` is true.
    """
    u, a_in, a_out = grid[0], grid[1], grid[2]
    last = u.shape[0] - 1
    c_in, c_out, q_d = charging_gain, discharging_gain, desired_flow_kg_s
    q_lo, q_hi = c_in * a_in[0] - c_out * a_out[0], c_in * a_in[last] - c_out * a_out[last]
    if not q_hi > q_lo or not math.isfinite(q_d):
        return u[(last + 1) // 2], True
    if q_d <= q_lo:
        return u[0], q_d < q_lo
    if q_d >= q_hi:
        return u[last], q_d > q_hi
    # bisection on the grid: q_m(u_lo) < q_d <= q_m(u_hi), q_m evaluated only where needed
    lo, hi = 0, last
    while hi - lo > 1:
        mid = (lo + hi) // 2
        q_mid = c_in * a_in[mid] - c_out * a_out[mid]
        if q_mid < q_d:
            lo, q_lo = mid, q_mid
        else:
            hi, q_hi = mid, q_mid
    return u[lo] + (q_d - q_lo) / (q_hi - q_lo) * (u[hi] - u[lo]), False


@functools.lru_cache(maxsize=16)
def _load(path: str, _mtime_ns: int, _size: int) -> AreaMap:
    """The map of ``path`` as it was at that modification time and size (the cache's key)."""
    try:
        text = read_text(Path(path), MAX_YAML_BYTES, 'an area map')
    except FileNotFoundError:
        msg = f'area map {path} does not exist; create it with `pneumatic-arc identify-valve`.'
        raise AreaMapError(msg) from None
    except InputBoundError as exc:
        raise AreaMapError(f'area map {exc}') from None
    except (OSError, UnicodeDecodeError) as exc:
        raise AreaMapError(f'area map {path}: cannot read it ({exc}).') from None
    return AreaMap.parse(text, path)


def fit_area_map(voltage_v: np.ndarray, charging_area_m2: np.ndarray, discharging_area_m2: np.ndarray,
                 *, leak_floor_m2: float, source: str = '') -> AreaMap:
    """A strictly monotone map from per-voltage area measurements (noisy, possibly non-monotone)."""
    step = max(leak_floor_m2, 1e-12) * MIN_RELATIVE_STEP
    a_in = strictly_increasing(np.asarray(charging_area_m2, dtype=float), step)
    a_out = strictly_increasing(np.asarray(discharging_area_m2, dtype=float)[::-1], step)[::-1]
    return AreaMap(np.asarray(voltage_v, dtype=float), a_in, a_out, source=source)

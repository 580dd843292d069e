"""The off-line fitted effective throttling area A_e(u) per flow path (seed Fig. 2).

A map is a voltage grid with one area per grid point for each path: the charging area rises
with u, the discharging area falls. Both are kept *strictly* monotone (leakage included), so
the net virtual flow q_m(u) = c_in A_in(u) - c_out A_out(u) is strictly increasing and Step 3's
inverse exists even across the closed centre, where the valve sits when pressure is held.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from ruamel.yaml import YAML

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

    def areas(self, voltage_v: float) -> tuple[float, float]:
        """(A_in, A_out) [m^2] at ``voltage_v``, interpolated linearly."""
        return (float(np.interp(voltage_v, self.voltage_v, self.charging_area_m2)),
                float(np.interp(voltage_v, self.voltage_v, self.discharging_area_m2)))

    def net_flow_nodes(self, charging_gain: float, discharging_gain: float) -> np.ndarray:
        """q_m at every grid voltage for q_m(u) = c_in A_in(u) - c_out A_out(u) [kg/s]."""
        return charging_gain * self.charging_area_m2 - discharging_gain * self.discharging_area_m2

    def invert(self, desired_flow_kg_s: float, charging_gain: float, discharging_gain: float) -> tuple[float, bool]:
        """Step 3: the voltage whose net flow is ``desired_flow_kg_s``; (u, saturated).

        q_m(u) is piecewise linear on the grid and strictly increasing when either gain is
        positive, so the inverse is exact; outside [q_m(0), q_m(10)] the end voltage is returned
        and ``saturated`` is true.
        """
        q = self.net_flow_nodes(charging_gain, discharging_gain)
        if not q[-1] > q[0] or not np.isfinite(desired_flow_kg_s):
            return float(self.voltage_v[len(self.voltage_v) // 2]), True
        if desired_flow_kg_s <= q[0]:
            return float(self.voltage_v[0]), bool(desired_flow_kg_s < q[0])
        if desired_flow_kg_s >= q[-1]:
            return float(self.voltage_v[-1]), bool(desired_flow_kg_s > q[-1])
        return float(np.interp(desired_flow_kg_s, q, self.voltage_v)), False

    # --- files ---------------------------------------------------------------------------
    def save(self, path: Path, header: str) -> None:
        """Write the map as YAML with a comment header saying where it came from."""
        lines = [f'# {line}' for line in header.splitlines()]
        lines.append('voltage_v: [' + ', '.join(f'{v:.4f}' for v in self.voltage_v) + ']')
        lines.append('charging_area_m2: [' + ', '.join(f'{a:.6e}' for a in self.charging_area_m2) + ']')
        lines.append('discharging_area_m2: [' + ', '.join(f'{a:.6e}' for a in self.discharging_area_m2) + ']')
        path.write_text('\n'.join(lines) + '\n')

    @classmethod
    def load(cls, path: Path) -> AreaMap:
        """Read a map written by :meth:`save`."""
        try:
            data = YAML(typ='safe', pure=True).load(path.read_text())
        except FileNotFoundError:
            msg = f'area map {path} does not exist; create it with `pneumatic-arc identify-valve`.'
            raise AreaMapError(msg) from None
        except Exception as exc:  # ruamel raises many types for bad YAML
            msg = f'area map {path} is not valid YAML: {exc}'
            raise AreaMapError(msg) from None
        keys = ('voltage_v', 'charging_area_m2', 'discharging_area_m2')
        if not isinstance(data, dict) or any(k not in data for k in keys):
            msg = f'area map {path} must have the keys {", ".join(keys)}.'
            raise AreaMapError(msg)
        arrays = [np.asarray(data[k], dtype=float) for k in keys]
        return cls(arrays[0], arrays[1], arrays[2], source=str(path))


def fit_area_map(voltage_v: np.ndarray, charging_area_m2: np.ndarray, discharging_area_m2: np.ndarray,
                 *, leak_floor_m2: float, source: str = '') -> AreaMap:
    """A strictly monotone map from per-voltage area measurements (noisy, possibly non-monotone)."""
    step = max(leak_floor_m2, 1e-12) * MIN_RELATIVE_STEP
    a_in = strictly_increasing(np.asarray(charging_area_m2, dtype=float), step)
    a_out = strictly_increasing(np.asarray(discharging_area_m2, dtype=float)[::-1], step)[::-1]
    return AreaMap(np.asarray(voltage_v, dtype=float), a_in, a_out, source=source)

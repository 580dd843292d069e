"""Sensors: pressure transducers (lag, noise, 16-bit quantisation of a gauge range), position.

The lag is a first-order state integrated with the plant; noise and quantisation are applied
when the controller samples. All randomness comes from the ``numpy.random.Generator`` passed in.
"""

from __future__ import annotations

import numpy as np


def read_pressure_pa(lagged_pa: float, noise: float, *, ambient_pa: float, noise_std_pa: float,
                     range_pa: float, bits: int, quantise: bool) -> float:
    """Absolute pressure as a gauge transducer reports it: noise, clip to its range, quantise."""
    gauge = lagged_pa - ambient_pa + noise_std_pa * noise
    gauge = min(max(gauge, 0.0), range_pa)
    if quantise:
        lsb = range_pa / (2**bits - 1)
        gauge = round(gauge / lsb) * lsb
    return gauge + ambient_pa


def standard_normals(rng: np.random.Generator, count: int, enabled: bool) -> np.ndarray:
    """``count`` standard normal draws, or zeros (no draw, so the stream stays put) when disabled."""
    if not enabled:
        return np.zeros(count)
    return rng.standard_normal(count)

"""Sensors: pressure transducers (lag, noise, 16-bit quantisation of a gauge range), position.

The lag is a first-order state integrated with the plant; noise and quantisation are applied
when the controller samples. All randomness comes from the ``numpy.random.Generator`` passed in.
"""

from __future__ import annotations

import numpy as np
from numba import njit


class PressureSensor:
    """A gauge transducer: noise, clip to its range, quantise to ``bits`` (constants kept once)."""

    def __init__(self, *, ambient_pa: float, noise_std_pa: float, range_pa: float, bits: int,
                 quantise: bool) -> None:
        self.ambient_pa = ambient_pa
        self.noise_std_pa = noise_std_pa
        self.range_pa = range_pa
        self.lsb_pa = range_pa / (2**bits - 1) if quantise else 0.0

    def read(self, lagged_pa: float, noise: float) -> float:
        """Absolute pressure reported for the (lagged) true pressure and one standard normal draw."""
        return read_gauge(lagged_pa, noise, self.ambient_pa, self.noise_std_pa, self.range_pa, self.lsb_pa)


@njit(cache=True, error_model='numpy')
def read_gauge(lagged_pa: float, noise: float, ambient_pa: float, noise_std_pa: float, range_pa: float,
               lsb_pa: float) -> float:
    """Absolute pressure a gauge transducer reports: noise, clipped to its range, rounded to its
    least significant bit ``lsb_pa`` (0: not quantised)."""
    gauge = lagged_pa - ambient_pa + noise_std_pa * noise
    gauge = min(max(gauge, 0.0), range_pa)
    if lsb_pa:
        gauge = round(gauge / lsb_pa) * lsb_pa
    return gauge + ambient_pa


def read_pressure_pa(lagged_pa: float, noise: float, *, ambient_pa: float, noise_std_pa: float,
                     range_pa: float, bits: int, quantise: bool) -> float:
    """Absolute pressure as a gauge transducer reports it (one-off form of PressureSensor.read)."""
    return PressureSensor(ambient_pa=ambient_pa, noise_std_pa=noise_std_pa, range_pa=range_pa, bits=bits,
                          quantise=quantise).read(lagged_pa, noise)


class NormalStream:
    """Standard normal draws from ``rng``, ``take(count)`` at a time, in exactly the order successive
    ``rng.standard_normal(count)`` calls give them, but drawn :attr:`BLOCK` at a time: every call
    into numpy's generator releases and retakes the GIL, which cost ~19 µs a call (a 15 % slower
    run) whenever another thread lives in the process, as in a Dask worker. Disabled, it hands out
    zeros and draws nothing, so the stream stays put."""

    BLOCK = 4096

    def __init__(self, rng: np.random.Generator, enabled: bool) -> None:
        self.rng = rng
        self.enabled = enabled
        self._block: list[float] = []
        self._next = 0

    def take(self, count: int) -> list[float]:
        """The next ``count`` draws (zeros when disabled)."""
        if not self.enabled:
            return [0.0] * count
        end = self._next + count
        if end > len(self._block):
            self._block = self._block[self._next:] + self.rng.standard_normal(max(self.BLOCK, count)).tolist()
            self._next, end = 0, count
        drawn = self._block[self._next:end]
        self._next = end
        return drawn

    def take_array(self, count: int) -> np.ndarray:
        """The next ``count`` draws as an array, the same values :meth:`take` would give (a long
        stretch at once: the compiled loop's noise for a whole run)."""
        if not self.enabled:
            return np.zeros(count)
        rest = self._block[self._next:]
        if count <= len(rest):
            self._next += count
            return np.array(rest[:count])
        need = count - len(rest)
        fresh = self.rng.standard_normal(max(self.BLOCK, need))
        self._block, self._next = fresh[need:].tolist(), 0
        return np.concatenate([np.array(rest, dtype=np.float64), fresh[:need]])

"""The one compiled look-up of a point's segment in a strictly increasing grid (area maps, tables)."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, error_model='numpy')
def segment(xs: np.ndarray, x: float) -> int:
    """i with xs[i] <= x < xs[i + 1], by bisection; the caller has checked xs[0] <= x < xs[-1]."""
    lo, hi = 0, xs.shape[0] - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if xs[mid] <= x:
            lo = mid
        else:
            hi = mid
    return lo

"""The first-order low-pass of both controllers' filters, sampled every period.

For a signal u held over each period T, the exact discretisation of tau dx/dt = u - x is

    x_k = x_{k-1} + w (u_k - x_{k-1}),    w = 1 - exp(-T/tau),

and tau = 0 is no filter (w = 1, x = u). Used by PID's derivative filter, ARC's regression
filter (Step 2) and the play inverse's decision and noise averages (``backlash``).
"""

from __future__ import annotations

import math

from numba import njit


@njit(cache=True, error_model='numpy', inline='always')
def weight(time_constant_s: float, period_s: float) -> float:
    """w = 1 - exp(-T/tau) (module docstring); 1 for tau = 0."""
    return 1.0 - math.exp(-period_s / time_constant_s) if time_constant_s > 0.0 else 1.0

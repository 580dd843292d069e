"""3x3 matrix products on tuples, in the order of operations of the BLAS kernels numpy's ``@`` calls.

A 3x3 product through ``@`` in compiled code is a BLAS call and two allocations; per period that
costs more than the filter's arithmetic. The functions here compute the same numbers on tuples
(held in registers, nothing allocated), each sum written as the fused multiply-adds the BLAS
kernels use on a CPU with FMA:

- :func:`mat_mat`, like ``dgemm``: ``C_ij = fma(x_i2, y_2j, fma(x_i1, y_1j, fma(x_i0, y_0j, 0)))``;
- :func:`mat_vec`, like ``dgemv``: ``y_i = fma(m_i2, v_2, m_i0 v_0 + m_i1 v_1) + 0`` (the first two
  products rounded and added, the third fused; ``+ 0`` gives an exact zero the BLAS's sign, +0).

:func:`fma` is LLVM's ``llvm.fma.f64``: ``a b + c`` rounded once, the FMA instruction where the CPU
has one and a correctly rounded library call where it does not, so the result is the same on
every machine.
"""

from __future__ import annotations

import math
from fractions import Fraction
from typing import Any

import numba
from numba import njit, types
from numba.extending import intrinsic

Vector = tuple[float, float, float]
Matrix = tuple[Vector, Vector, Vector]


def _fma_typing(typingctx: Any, a: Any, b: Any, c: Any) -> Any:
    """``llvm.fma.f64`` for compiled code (numba's documented extension API, :func:`numba.extending.intrinsic`)."""
    signature = types.float64(types.float64, types.float64, types.float64)

    def codegen(context: Any, builder: Any, sig: Any, args: Any) -> Any:
        return builder.fma(*args)

    return signature, codegen


def _fma_interpreted(a: float, b: float, c: float) -> float:
    """``a b + c`` rounded once, in Python (``NUMBA_DISABLE_JIT=1``, where no intrinsic can run): the exact
    sum as a fraction, rounded to the nearest float; infinities and NaN as IEEE arithmetic gives them."""
    if not (math.isfinite(a) and math.isfinite(b)):
        return a * b + c
    if not math.isfinite(c):
        return c  # a finite product, however large, leaves an infinite or NaN addend as it is
    exact = Fraction(a) * Fraction(b) + Fraction(c)
    try:
        return float(exact)
    except OverflowError:  # beyond the largest float: rounded to infinity, as IEEE does
        return math.inf if exact > 0 else -math.inf


_fma: Any = _fma_interpreted if getattr(numba.config, 'DISABLE_JIT', 0) else intrinsic(_fma_typing)


@njit(cache=True, error_model='numpy', inline='always')
def fma(a: float, b: float, c: float) -> float:
    """``a b + c`` with one rounding (module docstring)."""
    return _fma(a, b, c)


@njit(cache=True, error_model='numpy', inline='always')
def _row_times(x: Vector, y: Matrix) -> Vector:
    """Row ``x`` times ``y``, as ``dgemm`` sums each entry."""
    return (fma(x[2], y[2][0], fma(x[1], y[1][0], fma(x[0], y[0][0], 0.0))),
            fma(x[2], y[2][1], fma(x[1], y[1][1], fma(x[0], y[0][1], 0.0))),
            fma(x[2], y[2][2], fma(x[1], y[1][2], fma(x[0], y[0][2], 0.0))))


@njit(cache=True, error_model='numpy', inline='always')
def mat_mat(x: Matrix, y: Matrix) -> Matrix:
    """``x @ y`` (module docstring)."""
    return _row_times(x[0], y), _row_times(x[1], y), _row_times(x[2], y)


@njit(cache=True, error_model='numpy', inline='always')
def _dot(m: Vector, v: Vector) -> float:
    """One entry of :func:`mat_vec`."""
    return fma(m[2], v[2], m[0] * v[0] + m[1] * v[1]) + 0.0


@njit(cache=True, error_model='numpy', inline='always')
def mat_vec(m: Matrix, v: Vector) -> Vector:
    """``m @ v`` (module docstring)."""
    return _dot(m[0], v), _dot(m[1], v), _dot(m[2], v)


@njit(cache=True, error_model='numpy', inline='always')
def transpose(m: Matrix) -> Matrix:
    """``m.T``."""
    return (m[0][0], m[1][0], m[2][0]), (m[0][1], m[1][1], m[2][1]), (m[0][2], m[1][2], m[2][2])

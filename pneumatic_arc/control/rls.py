"""Least squares with forgetting and discontinuous projection (seed Eq. 19-22), discretised.

Linear regression y = phi^T beta (Eq. 19). With prediction error eps = phi^T beta_hat - y and
normalisation n = 1 + nu phi^T Gamma phi, one Euler step of period T is

.. math::

    \\hat\\beta \\leftarrow \\mathrm{Proj}\\big(\\hat\\beta - T\\,\\Gamma\\varphi\\,\\varepsilon / n\\big), \\qquad
    \\Gamma \\leftarrow \\Gamma + T\\big(\\alpha\\Gamma - \\Gamma\\varphi\\varphi^T\\Gamma / n\\big)

(Eq. 20-22; the seed's Eq. 21 lost the prediction error eps, and Eq. 22's normaliser is taken
as phi^T Gamma phi as in Yao's papers). The forgetting term is dropped while the largest
eigenvalue of Gamma exceeds ``gain_limit``, so Gamma stays bounded. Proj is the projection on
the box [lower, upper], which for a box is the component-wise clip.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


def project(values: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Discontinuous projection onto the known bounds (component-wise for a box)."""
    return np.minimum(np.maximum(values, lower), upper)


class ProjectedLeastSquares:
    """Recursive estimate of ``beta`` from (phi, y) pairs, bounded to [lower, upper]."""

    def __init__(self, initial: np.ndarray, lower: np.ndarray, upper: np.ndarray, *, initial_gain: float,
                 forgetting_per_s: float, normalisation: float, gain_limit: float) -> None:
        self.beta = np.array(initial, dtype=float)
        self.lower = np.asarray(lower, dtype=float)
        self.upper = np.asarray(upper, dtype=float)
        if np.any(self.lower > self.upper) or np.any(self.beta < self.lower) or np.any(self.beta > self.upper):
            msg = 'least squares: need lower <= initial <= upper for every parameter.'
            raise ValueError(msg)
        self.gamma = np.eye(len(self.beta)) * initial_gain
        self.forgetting_per_s = forgetting_per_s
        self.normalisation = normalisation
        self.gain_limit = gain_limit
        self.prediction_error = 0.0

    def update(self, phi: np.ndarray, y: float, period_s: float) -> np.ndarray:
        """One step with regressor ``phi`` and output ``y``; non-finite data are skipped."""
        eps = least_squares_step(self.beta, self.gamma, np.ascontiguousarray(phi, dtype=np.float64), float(y), period_s,
                    self.lower, self.upper, self.forgetting_per_s, self.normalisation, self.gain_limit)
        if math.isfinite(eps):
            self.prediction_error = eps
        return self.beta


@njit(cache=True, error_model='numpy')
def least_squares_step(beta: np.ndarray, gamma: np.ndarray, phi: np.ndarray, y: float, period_s: float,
                       lower: np.ndarray, upper: np.ndarray, forgetting_per_s: float, normalisation: float,
                       gain_limit: float) -> float:
    """Eq. (20)-(22) in place on beta and gamma; returns eps, or NaN when the step was skipped."""
    n_par = beta.shape[0]
    for i in range(n_par):
        if not math.isfinite(phi[i]):
            return math.nan
    if not math.isfinite(y):
        return math.nan
    # written out, not BLAS: for seven parameters the library call costs more than the sums
    g_phi = np.zeros(n_par)
    phi_g_phi = phi_beta = trace = 0.0
    for i in range(n_par):
        for j in range(n_par):
            g_phi[i] += gamma[i, j] * phi[j]
        phi_g_phi += phi[i] * g_phi[i]
        phi_beta += phi[i] * beta[i]
        trace += gamma[i, i]
    n = 1.0 + normalisation * phi_g_phi
    # eps = phi^T beta_hat - y
    eps = phi_beta - y
    if not (math.isfinite(n) and math.isfinite(eps)):
        return math.nan
    # beta_hat <- Proj(beta_hat - T Gamma phi eps / n), Eq. (20)-(21)
    for i in range(n_par):
        beta[i] = min(max(beta[i] - period_s * g_phi[i] * eps / n, lower[i]), upper[i])
    # Gamma <- Gamma + T (alpha Gamma - Gamma phi phi^T Gamma / n), Eq. (22)
    forgetting = forgetting_per_s if trace < gain_limit else 0.0
    for i in range(n_par):
        for j in range(n_par):
            gamma[i, j] += period_s * (forgetting * gamma[i, j] - g_phi[i] * g_phi[j] / n)
    return eps

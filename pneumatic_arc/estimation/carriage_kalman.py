"""Kalman filter of the carriage: position, velocity and acceleration from the position and velocity sensors.

The motion controllers need x, x' and x'' (Yao's backstepping takes the force's derivative, the
state controller an acceleration feedback); the rig measures position (a few µm of noise) and
reports velocity (about 1 mm/s of noise). The model is the constant-acceleration chain with a white
jerk w, sampled every T, as Eq. (23)-(24) are for a pressure one order lower:

.. math::

    x(k) = A x(k-1) + B w(k-1),\\quad y(k) = C x(k) + v(k),\\quad
    A = \\begin{bmatrix}1 & T & T^2/2\\\\ 0 & 1 & T\\\\ 0 & 0 & 1\\end{bmatrix},\\;
    B = \\begin{bmatrix}T^3/6\\\\ T^2/2\\\\ T\\end{bmatrix},\\;
    C = \\begin{bmatrix}1 & 0 & 0\\\\ 0 & 1 & 0\\end{bmatrix},

with Q = B B^T sigma_j^2 and R = diag(sigma_x^2, sigma_v^2), and the update of Eq. (25):
K = P(k|k-1) C^T (C P(k|k-1) C^T + R)^-1, P(k) = (I - K C) P(k|k-1). A reading that is not
finite is skipped (predict only). Compiled (:func:`update_carriage`), shared by the class, the
compiled closed loop and the nodes; the tests check it against filterpy's ``KalmanFilter``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from pneumatic_arc.estimation import products

# slots of the filter's state vector: the estimate, the covariance (row-major 3x3), the innovations
S_X, S_V, S_A = 0, 1, 2
S_P = 3
S_INNOVATION_X, S_INNOVATION_V, S_REJECTED = 12, 13, 14
N_STATE = 15
C_T, C_Q, C_RX, C_RV = range(4)
N_CONSTANTS = 4


def constants(period_s: float, position_noise_m: float, velocity_noise_m_per_s: float,
              jerk_noise_m_per_s3: float) -> np.ndarray:
    """T, sigma_j^2, sigma_x^2, sigma_v^2 packed for :func:`update_carriage`."""
    return np.array([period_s, jerk_noise_m_per_s3**2, position_noise_m**2, velocity_noise_m_per_s**2])


def initial_state(position_m: float, velocity_m_per_s: float, position_std_m: float = 1e-3,
                  velocity_std_m_per_s: float = 0.01, acceleration_std_m_per_s2: float = 1.0) -> np.ndarray:
    """The state vector at the first reading: x and x' as read, x'' = 0, P0 diagonal."""
    x = np.zeros(N_STATE)
    x[S_X], x[S_V] = position_m, velocity_m_per_s if math.isfinite(velocity_m_per_s) else 0.0
    p = np.diag([position_std_m**2, velocity_std_m_per_s**2, acceleration_std_m_per_s2**2])
    x[S_P:S_P + 9] = p.ravel()
    return x


def model_matrices(period_s: float, jerk_noise_m_per_s3: float, position_noise_m: float,
                   velocity_noise_m_per_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(A, B Q B^T, C, R) of the module docstring."""
    t = period_s
    a = np.array([[1.0, t, 0.5 * t * t], [0.0, 1.0, t], [0.0, 0.0, 1.0]])
    b = np.array([[t**3 / 6.0], [0.5 * t * t], [t]])
    c = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    r = np.diag([position_noise_m**2, velocity_noise_m_per_s**2])
    return a, b @ b.T * jerk_noise_m_per_s3**2, c, r


@njit(cache=True, error_model='numpy')
def update_carriage(s: np.ndarray, c: np.ndarray, position_m: float, velocity_m_per_s: float) -> None:
    """One step of the filter (module docstring) on the state vector ``s`` in place. The matrices are
    tuples and their products :mod:`~pneumatic_arc.estimation.products`' (nothing is allocated)."""
    t, q = c[C_T], c[C_Q]
    a = ((1.0, t, 0.5 * t * t), (0.0, 1.0, t), (0.0, 0.0, 1.0))
    b = (t * t * t / 6.0, 0.5 * t * t, t)
    p = ((s[S_P], s[S_P + 1], s[S_P + 2]), (s[S_P + 3], s[S_P + 4], s[S_P + 5]), (s[S_P + 6], s[S_P + 7], s[S_P + 8]))
    # x(k|k-1) = A x(k-1); P(k|k-1) = A P A^T + B Q B^T
    xp = products.mat_vec(a, (s[S_X], s[S_V], s[S_A]))
    apa = products.mat_mat(products.mat_mat(a, p), products.transpose(a))
    pp = ((apa[0][0] + q * (b[0] * b[0]), apa[0][1] + q * (b[0] * b[1]), apa[0][2] + q * (b[0] * b[2])),
          (apa[1][0] + q * (b[1] * b[0]), apa[1][1] + q * (b[1] * b[1]), apa[1][2] + q * (b[1] * b[2])),
          (apa[2][0] + q * (b[2] * b[0]), apa[2][1] + q * (b[2] * b[1]), apa[2][2] + q * (b[2] * b[2])))
    if not (math.isfinite(position_m) and math.isfinite(velocity_m_per_s)):
        s[S_X], s[S_V], s[S_A] = xp
        _store_covariance(s, pp)
        s[S_INNOVATION_X] = s[S_INNOVATION_V] = 0.0
        s[S_REJECTED] = 1.0
        return
    # S = C P C^T + R, with C picking x and x'
    s00, s01, s11 = pp[0][0] + c[C_RX], pp[0][1], pp[1][1] + c[C_RV]
    det = s00 * s11 - s01 * s01
    i00, i01, i11 = s11 / det, -s01 / det, s00 / det
    # K = P C^T S^-1 (3 x 2)
    k0 = (pp[0][0] * i00 + pp[0][1] * i01, pp[1][0] * i00 + pp[1][1] * i01, pp[2][0] * i00 + pp[2][1] * i01)
    k1 = (pp[0][0] * i01 + pp[0][1] * i11, pp[1][0] * i01 + pp[1][1] * i11, pp[2][0] * i01 + pp[2][1] * i11)
    nu_x, nu_v = position_m - xp[0], velocity_m_per_s - xp[1]
    # x(k) = x(k|k-1) + K (y - C x(k|k-1)); P(k) = (I - K C) P(k|k-1)
    s[S_X] = xp[0] + k0[0] * nu_x + k1[0] * nu_v
    s[S_V] = xp[1] + k0[1] * nu_x + k1[1] * nu_v
    s[S_A] = xp[2] + k0[2] * nu_x + k1[2] * nu_v
    # I - K C entry by entry (0 - k, not -k: an exact zero keeps the sign the subtraction gives it)
    i_kc = ((1.0 - k0[0], 0.0 - k1[0], 0.0), (0.0 - k0[1], 1.0 - k1[1], 0.0), (0.0 - k0[2], 0.0 - k1[2], 1.0))
    _store_covariance(s, products.mat_mat(i_kc, pp))
    s[S_INNOVATION_X], s[S_INNOVATION_V], s[S_REJECTED] = nu_x, nu_v, 0.0


@njit(cache=True, error_model='numpy', inline='always')
def _store_covariance(s: np.ndarray, p: products.Matrix) -> None:
    """P into its nine slots of the state vector, row by row."""
    s[S_P], s[S_P + 1], s[S_P + 2] = p[0]
    s[S_P + 3], s[S_P + 4], s[S_P + 5] = p[1]
    s[S_P + 6], s[S_P + 7], s[S_P + 8] = p[2]


class CarriageKalman:
    """The filter of the module docstring for one set of noise levels (:func:`update_carriage`)."""

    def __init__(self, period_s: float, position_noise_m: float, velocity_noise_m_per_s: float,
                 jerk_noise_m_per_s3: float, position_m: float, velocity_m_per_s: float) -> None:
        self.period_s = period_s
        self.state = initial_state(position_m, velocity_m_per_s)
        self.set_noise(position_noise_m, velocity_noise_m_per_s, jerk_noise_m_per_s3)

    def set_noise(self, position_noise_m: float, velocity_noise_m_per_s: float, jerk_noise_m_per_s3: float) -> None:
        """New noise levels from the next update on (estimate and covariance are kept)."""
        self.constants = constants(self.period_s, position_noise_m, velocity_noise_m_per_s, jerk_noise_m_per_s3)

    def update(self, position_m: float, velocity_m_per_s: float) -> tuple[float, float, float]:
        """One step; returns (x [m], x' [m/s], x'' [m/s^2])."""
        update_carriage(self.state, self.constants, float(position_m), float(velocity_m_per_s))
        return float(self.state[S_X]), float(self.state[S_V]), float(self.state[S_A])

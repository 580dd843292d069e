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
    """One step of the filter (module docstring) on the state vector ``s`` in place."""
    t, q = c[C_T], c[C_Q]
    a = np.array([[1.0, t, 0.5 * t * t], [0.0, 1.0, t], [0.0, 0.0, 1.0]])
    b = np.array([t * t * t / 6.0, 0.5 * t * t, t])
    p = s[S_P:S_P + 9].reshape(3, 3)
    # x(k|k-1) = A x(k-1); P(k|k-1) = A P A^T + B Q B^T
    xp = a @ s[S_X:S_A + 1]
    pp = a @ p @ a.T + q * np.outer(b, b)
    if not (math.isfinite(position_m) and math.isfinite(velocity_m_per_s)):
        s[S_X:S_A + 1] = xp
        s[S_P:S_P + 9] = pp.ravel()
        s[S_INNOVATION_X] = s[S_INNOVATION_V] = 0.0
        s[S_REJECTED] = 1.0
        return
    # S = C P C^T + R, with C picking x and x'
    s00, s01, s11 = pp[0, 0] + c[C_RX], pp[0, 1], pp[1, 1] + c[C_RV]
    det = s00 * s11 - s01 * s01
    i00, i01, i11 = s11 / det, -s01 / det, s00 / det
    # K = P C^T S^-1 (3 x 2)
    k = np.empty((3, 2))
    for r in range(3):
        k[r, 0] = pp[r, 0] * i00 + pp[r, 1] * i01
        k[r, 1] = pp[r, 0] * i01 + pp[r, 1] * i11
    nu_x, nu_v = position_m - xp[0], velocity_m_per_s - xp[1]
    # x(k) = x(k|k-1) + K (y - C x(k|k-1)); P(k) = (I - K C) P(k|k-1)
    for r in range(3):
        s[S_X + r] = xp[r] + k[r, 0] * nu_x + k[r, 1] * nu_v
    kc = np.zeros((3, 3))
    kc[:, 0], kc[:, 1] = k[:, 0], k[:, 1]
    s[S_P:S_P + 9] = ((np.eye(3) - kc) @ pp).ravel()
    s[S_INNOVATION_X], s[S_INNOVATION_V], s[S_REJECTED] = nu_x, nu_v, 0.0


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

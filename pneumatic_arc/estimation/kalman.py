"""Kalman filter of the seed's Section 3 (Eq. 23-25) on x = [p, dp/dt] for one pressure.

Model, with sampling period T and white process noise w on the second derivative:

.. math::

    x(k) = A x(k-1) + B w(k-1),\\quad y(k) = C x(k) + v(k),\\quad
    A = \\begin{bmatrix}1 & T\\\\ 0 & 1\\end{bmatrix},\\;
    B = \\begin{bmatrix}T^2/2\\\\ T\\end{bmatrix},\\; C = [1\\;\\, 0].

The covariance update is P(k) = (I - K C) P(k|k-1); the seed's inverse there is a slip.
Written out for two states (about 1 µs a step in CPython); the tests check it against filterpy's
``KalmanFilter`` to 1e-9 and its limit gain against the discrete Riccati equation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from plant_sim.param_spec import ParameterError, param, validate


@dataclass(frozen=True)
class KalmanParams:
    """Noise model of one pressure channel."""

    process_noise_pa_per_s2: float = param(3.0e6, unit='Pa/s^2', lo=0.0, lo_open=True, hi=1e12,
                                           doc='std of the white second derivative w (Q = std^2)')
    measurement_noise_pa: float = param(500.0, unit='Pa', lo=0.0, lo_open=True, hi=1e6,
                                        doc='std of the sensor noise v (R = std^2)')
    initial_pressure_std_pa: float = param(5000.0, unit='Pa', lo=0.0, lo_open=True, hi=1e7,
                                           doc='std of the first estimate of p')
    initial_rate_std_pa_per_s: float = param(1e5, unit='Pa/s', lo=0.0, lo_open=True, hi=1e9,
                                             doc='std of the first estimate of dp/dt')
    plausible_min_pa: float = param(1.0e3, unit='Pa', lo=0.0, hi=1e5,
                                    doc='a reading below this (absolute: near vacuum) is a sensor fault: skipped')
    plausible_max_pa: float = param(1.0e7, unit='Pa', lo=1e5, hi=1e9,
                                    doc='a reading above this, below plausible_min_pa, or not finite is a sensor '
                                        'fault: skipped (predict only)')

    def __post_init__(self) -> None:
        validate(self, 'KalmanParams')
        if self.plausible_min_pa >= self.plausible_max_pa:
            msg = 'KalmanParams: plausible_min_pa must be below plausible_max_pa.'
            raise ParameterError(msg)


def model_matrices(period_s: float, params: KalmanParams) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(A, B Q B^T, C, R) of Eq. (23)-(24)."""
    a = np.array([[1.0, period_s], [0.0, 1.0]])
    b = np.array([[0.5 * period_s**2], [period_s]])
    bqb = b @ b.T * params.process_noise_pa_per_s2**2
    c = np.array([[1.0, 0.0]])
    r = np.array([[params.measurement_noise_pa**2]])
    return a, bqb, c, r


def steady_state_gain(period_s: float, params: KalmanParams) -> np.ndarray:
    """lim K(k) = [alpha, beta]^T from the discrete algebraic Riccati equation."""
    a, bqb, c, r = model_matrices(period_s, params)
    p_pred = scipy.linalg.solve_discrete_are(a.T, c.T, bqb, r)
    return (p_pred @ c.T / (c @ p_pred @ c.T + r)).ravel()


class PressureKalman:
    """Eq. (25) for one pressure: predict with A, correct with the measurement."""

    def __init__(self, period_s: float, params: KalmanParams, initial_pressure_pa: float) -> None:
        if not period_s > 0.0:
            msg = f'period_s must be positive, not {period_s!r}.'
            raise ValueError(msg)
        self.period_s = period_s
        self.set_params(params)
        self.pressure_pa = float(initial_pressure_pa)
        self.rate_pa_per_s = 0.0
        self.p00 = params.initial_pressure_std_pa**2
        self.p01 = 0.0
        self.p11 = params.initial_rate_std_pa_per_s**2
        self.innovation_pa = 0.0
        self.gain = (0.0, 0.0)
        self.rejected = False
        """The last reading was not plausible and was skipped."""

    def set_params(self, params: KalmanParams) -> None:
        """New noise model from the next update on (state and covariance are kept)."""
        self.params = params
        q = params.process_noise_pa_per_s2**2
        t = self.period_s
        # B Q B^T, written out
        self._q00, self._q01, self._q11 = 0.25 * t**4 * q, 0.5 * t**3 * q, t * t * q
        self._r = params.measurement_noise_pa**2

    @property
    def covariance(self) -> tuple[float, float, float, float]:
        """Row-major posterior covariance of [p, dp/dt]."""
        return self.p00, self.p01, self.p01, self.p11

    def update(self, measured_pa: float) -> tuple[float, float]:
        """One step of Eq. (25); returns (p, dp/dt).

        A reading no absolute pressure sensor can give (not finite, below ``plausible_min_pa``, above
        ``plausible_max_pa``) is a sensor fault: it is skipped (predict only) and ``rejected`` is set,
        so one wild value can neither overflow the state nor poison the filter for good.
        """
        t = self.period_s
        # x(k|k-1) = A x(k-1)
        p_pred = self.pressure_pa + t * self.rate_pa_per_s
        r_pred = self.rate_pa_per_s
        # P(k|k-1) = A P A^T + B Q B^T
        p00 = self.p00 + 2.0 * t * self.p01 + t * t * self.p11 + self._q00
        p01 = self.p01 + t * self.p11 + self._q01
        p11 = self.p11 + self._q11
        # NaN fails every comparison: rejected too
        self.rejected = not self.params.plausible_min_pa <= measured_pa <= self.params.plausible_max_pa
        if self.rejected:
            self.pressure_pa, self.rate_pa_per_s = p_pred, r_pred
            self.p00, self.p01, self.p11 = p00, p01, p11
            self.innovation_pa = 0.0
            return p_pred, r_pred
        # K = P C^T (C P C^T + R)^-1
        s = p00 + self._r
        k0, k1 = p00 / s, p01 / s
        # x(k) = x(k|k-1) + K (y - C x(k|k-1))
        innovation = measured_pa - p_pred
        self.pressure_pa = p_pred + k0 * innovation
        self.rate_pa_per_s = r_pred + k1 * innovation
        # P(k) = (I - K C) P(k|k-1)
        self.p00 = (1.0 - k0) * p00
        self.p01 = (1.0 - k0) * p01
        self.p11 = p11 - k1 * p01
        self.innovation_pa = innovation
        self.gain = (k0, k1)
        return self.pressure_pa, self.rate_pa_per_s

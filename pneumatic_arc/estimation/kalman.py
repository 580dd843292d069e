"""Kalman filter of the seed's Section 3 (Eq. 23-25) on x = [p, dp/dt] for one pressure.

Model, with sampling period T and white process noise w on the second derivative:

.. math::

    x(k) = A x(k-1) + B w(k-1),\\quad y(k) = C x(k) + v(k),\\quad
    A = \\begin{bmatrix}1 & T\\\\ 0 & 1\\end{bmatrix},\\;
    B = \\begin{bmatrix}T^2/2\\\\ T\\end{bmatrix},\\; C = [1\\;\\, 0].

The covariance update is P(k) = (I - K C) P(k|k-1); the seed's inverse there is a slip.

Driven by the model (``model_input``, chamber B only): the filter is told the rate f(k-1) that the
controller's model gives for the valve voltage the rig applied over the last period
(:mod:`pneumatic_arc.estimation.chamber_rate`), and its second state is the model's rate error d,
the same random walk (w then drives d, not the rate):

.. math::

    p(k) = p(k-1) + T (f(k-1) + d(k-1)) + \\tfrac{T^2}{2} w,\\quad d(k) = d(k-1) + T w,
    \\quad \\widehat{dp/dt}(k) = f(k-1) + d(k).

With f = 0 it is Eq. (23)-(25) bit for bit. A transient the command causes is then predicted
rather than followed, so the filter may trust its model more (a smaller w) without lagging it.

Written out for two states and compiled (:func:`update_state`, shared by the class the nodes use
and the compiled closed loop); the tests check it against filterpy's
``KalmanFilter`` to 1e-9 and its limit gain against the discrete Riccati equation.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from numba import njit

from plant_sim.param_spec import ParameterError, param, validate


@dataclass(frozen=True)
class KalmanParams:
    """The estimator's noise models: chamber B's and the supply's pressure (Eq. 23-25), chamber A's
    pressure and the carriage (:mod:`pneumatic_arc.estimation.carriage_kalman`)."""

    process_noise_pa_per_s2: float = param(3.0e6, unit='Pa/s^2', lo=0.0, lo_open=True, hi=1e12,
                                           doc='std of the white second derivative w (Q = std^2); with '
                                               "model_input, of the model's rate error")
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
    model_input: bool = param(False, unit='', doc="chamber B's filter predicts with the model's rate for the valve "
                                                 "voltage the rig applied (Eq. 1-2, C_q = 1); w then drives the "
                                                 "model's rate error")
    chamber_a_process_noise_pa_per_s2: float = param(3.0e6, unit='Pa/s^2', lo=0.0, lo_open=True, hi=1e12,
                                                     doc="chamber A's filter: std of its white second derivative "
                                                         "(with chamber_a_model_input, of the model's rate error)")
    chamber_a_model_input: bool = param(False, unit='', doc="chamber A's filter predicts with the model's rate for "
                                                           "valve A's applied voltage, as chamber B's with model_input")
    position_noise_m: float = param(5.0e-6, unit='m', lo=0.0, lo_open=True, hi=0.01,
                                    doc="the carriage's filter: std of the position sensor's noise")
    velocity_noise_m_per_s: float = param(1.0e-3, unit='m/s', lo=0.0, lo_open=True, hi=1.0,
                                          doc="the carriage's filter: std of the reported velocity's noise")
    jerk_noise_m_per_s3: float = param(100.0, unit='m/s^3', lo=0.0, lo_open=True, hi=1e6,
                                       doc="the carriage's filter: std of its white jerk (how fast it lets the "
                                           "acceleration change)")

    VALVE_A_FIELDS = ('chamber_a_process_noise_pa_per_s2', 'chamber_a_model_input', 'position_noise_m',
                      'velocity_noise_m_per_s', 'jerk_noise_m_per_s3')
    """The fields valve A's controllers use (their session files hold them; chamber B's the others)."""

    def __post_init__(self) -> None:
        validate(self, 'KalmanParams')
        if self.plausible_min_pa >= self.plausible_max_pa:
            msg = 'KalmanParams: plausible_min_pa must be below plausible_max_pa.'
            raise ParameterError(msg)

    def chamber_a(self) -> KalmanParams:
        """The noise model of chamber A's filter: chamber B's with chamber A's process noise and model input."""
        return dataclasses.replace(self, process_noise_pa_per_s2=self.chamber_a_process_noise_pa_per_s2,
                                   model_input=self.chamber_a_model_input)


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
    import scipy.linalg  # here: a node that never asks for the gain starts without it (0.15 s of CPU)

    a, bqb, c, r = model_matrices(period_s, params)
    p_pred = scipy.linalg.solve_discrete_are(a.T, c.T, bqb, r)
    return (p_pred @ c.T / (c @ p_pred @ c.T + r)).ravel()


# slots of a filter's state vector and of its packed constants (for the compiled closed loop)
S_P, S_RATE, S_P00, S_P01, S_P11, S_INNOVATION, S_K0, S_K1, S_REJECTED, S_RATE_ERROR = range(10)
N_STATE = 10
C_T, C_Q00, C_Q01, C_Q11, C_R, C_MIN, C_MAX = range(7)
N_CONSTANTS = 7


def initial_state(params: KalmanParams, initial_pressure_pa: float) -> np.ndarray:
    """A filter's state vector at its first reading: p, dp/dt = 0 (and d = 0), P0 diagonal."""
    x = np.zeros(N_STATE)
    x[S_P] = float(initial_pressure_pa)
    x[S_P00] = params.initial_pressure_std_pa**2
    x[S_P11] = params.initial_rate_std_pa_per_s**2
    return x


def constants(period_s: float, params: KalmanParams) -> np.ndarray:
    """T, B Q B^T written out, R and the plausible range, packed for :func:`update_state`."""
    q = params.process_noise_pa_per_s2**2
    t = period_s
    c = np.empty(N_CONSTANTS)
    c[C_T] = t
    # B Q B^T, written out
    c[C_Q00], c[C_Q01], c[C_Q11] = 0.25 * t**4 * q, 0.5 * t**3 * q, t * t * q
    c[C_R] = params.measurement_noise_pa**2
    c[C_MIN], c[C_MAX] = params.plausible_min_pa, params.plausible_max_pa
    return c


@njit(cache=True, error_model='numpy')
def update_state(x: np.ndarray, c: np.ndarray, measured_pa: float, model_rate_pa_per_s: float) -> tuple[float, float]:
    """One step of Eq. (25) on the state vector ``x`` in place; returns (p, dp/dt).

    ``model_rate_pa_per_s`` is f(k-1), the model's rate over the period that just ended (0 for
    Eq. 23-25; module docstring): the prediction uses f + d, and d is the state that is corrected.

    A reading no absolute pressure sensor can give (not finite, below the plausible minimum or
    above the maximum) is a sensor fault: it is skipped (predict only) and the rejected flag set,
    so one wild value can neither overflow the state nor poison the filter for good.
    """
    t = c[C_T]
    # x(k|k-1) = A x(k-1) + [T f(k-1), 0]^T, the rate f + d
    r_pred = model_rate_pa_per_s + x[S_RATE_ERROR]
    p_pred = x[S_P] + t * r_pred
    # P(k|k-1) = A P A^T + B Q B^T
    p00 = x[S_P00] + 2.0 * t * x[S_P01] + t * t * x[S_P11] + c[C_Q00]
    p01 = x[S_P01] + t * x[S_P11] + c[C_Q01]
    p11 = x[S_P11] + c[C_Q11]
    # NaN fails every comparison: rejected too
    if not c[C_MIN] <= measured_pa <= c[C_MAX]:
        x[S_REJECTED] = 1.0
        x[S_P], x[S_RATE] = p_pred, r_pred
        x[S_P00], x[S_P01], x[S_P11] = p00, p01, p11
        x[S_INNOVATION] = 0.0
        return p_pred, r_pred
    x[S_REJECTED] = 0.0
    # K = P C^T (C P C^T + R)^-1
    s = p00 + c[C_R]
    k0, k1 = p00 / s, p01 / s
    # x(k) = x(k|k-1) + K (y - C x(k|k-1))
    innovation = measured_pa - p_pred
    x[S_P] = p_pred + k0 * innovation
    x[S_RATE_ERROR] += k1 * innovation
    x[S_RATE] = model_rate_pa_per_s + x[S_RATE_ERROR]
    # P(k) = (I - K C) P(k|k-1)
    x[S_P00] = (1.0 - k0) * p00
    x[S_P01] = (1.0 - k0) * p01
    x[S_P11] = p11 - k1 * p01
    x[S_INNOVATION] = innovation
    x[S_K0], x[S_K1] = k0, k1
    return x[S_P], x[S_RATE]


class PressureKalman:
    """Eq. (25) for one pressure: predict with A, correct with the measurement (:func:`update_state`)."""

    def __init__(self, period_s: float, params: KalmanParams, initial_pressure_pa: float) -> None:
        if not period_s > 0.0:
            msg = f'period_s must be positive, not {period_s!r}.'
            raise ValueError(msg)
        self.period_s = period_s
        self.state = initial_state(params, initial_pressure_pa)
        self.set_params(params)

    def set_params(self, params: KalmanParams) -> None:
        """New noise model from the next update on (state and covariance are kept)."""
        self.params = params
        self.constants = constants(self.period_s, params)

    def update(self, measured_pa: float, model_rate_pa_per_s: float = 0.0) -> tuple[float, float]:
        """One step of Eq. (25); returns (p, dp/dt); an implausible reading sets :attr:`rejected`.
        ``model_rate_pa_per_s``: the model's rate over the period that just ended (module docstring)."""
        return update_state(self.state, self.constants, float(measured_pa), float(model_rate_pa_per_s))

    @property
    def pressure_pa(self) -> float:
        """Estimate of p [Pa]."""
        return float(self.state[S_P])

    @property
    def rate_pa_per_s(self) -> float:
        """Estimate of dp/dt [Pa/s]."""
        return float(self.state[S_RATE])

    @property
    def p00(self) -> float:
        """Posterior variance of p [Pa^2]."""
        return float(self.state[S_P00])

    @property
    def p01(self) -> float:
        """Posterior covariance of p and dp/dt [Pa^2/s]."""
        return float(self.state[S_P01])

    @property
    def p11(self) -> float:
        """Posterior variance of dp/dt [Pa^2/s^2]."""
        return float(self.state[S_P11])

    @property
    def covariance(self) -> tuple[float, float, float, float]:
        """Row-major posterior covariance of [p, dp/dt]."""
        return self.p00, self.p01, self.p01, self.p11

    @property
    def innovation_pa(self) -> float:
        """The last accepted reading minus its prediction [Pa] (0 after a rejected one)."""
        return float(self.state[S_INNOVATION])

    @property
    def gain(self) -> tuple[float, float]:
        """The last Kalman gain K (0, 0 before the first accepted reading)."""
        return float(self.state[S_K0]), float(self.state[S_K1])

    @property
    def rejected(self) -> bool:
        """The last reading was not plausible and was skipped."""
        return bool(self.state[S_REJECTED])

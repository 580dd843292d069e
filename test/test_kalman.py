"""Eq. (23)-(25) written out, against filterpy and the discrete Riccati equation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter

from pneumatic_arc.estimation.kalman import KalmanParams, PressureKalman, model_matrices, steady_state_gain


def test_written_out_filter_equals_filterpy() -> None:
    params = KalmanParams()
    t = 1e-3
    ours = PressureKalman(t, params, 3e5)
    kf = KalmanFilter(dim_x=2, dim_z=1)
    a, bqb, c, r = model_matrices(t, params)
    kf.F, kf.Q, kf.H, kf.R = a, bqb, c, r
    kf.x = np.array([[3e5], [0.0]])
    kf.P = np.diag([params.initial_pressure_std_pa**2, params.initial_rate_std_pa_per_s**2])
    rng = np.random.default_rng(0)
    for k in range(2000):
        z = 3e5 + 4e4 * math.sin(k * 1e-3 * 3.0) + 500.0 * rng.standard_normal()
        p, rate = ours.update(z)
        kf.predict()
        # filterpy's default update uses the Joseph form; both equal (I - K C) P in exact arithmetic
        kf.update(np.array([[z]]))
        assert p == pytest.approx(kf.x[0, 0], rel=1e-12, abs=1e-6)
        assert rate == pytest.approx(kf.x[1, 0], rel=1e-9, abs=1e-6)
    assert ours.p00 == pytest.approx(kf.P[0, 0], rel=1e-6)


def test_gain_converges_to_the_riccati_solution() -> None:
    params = KalmanParams(process_noise_pa_per_s2=2e6)
    f = PressureKalman(1e-3, params, 3e5)  # an absolute pressure: 0 Pa is a sensor fault, not a signal
    for _ in range(5000):
        f.update(3e5)
    expected = steady_state_gain(1e-3, params)
    assert f.gain[0] == pytest.approx(expected[0], rel=1e-8)
    assert f.gain[1] == pytest.approx(expected[1], rel=1e-8)


def test_ramp_is_tracked_without_lag_and_noise_is_reduced() -> None:
    f = PressureKalman(1e-3, KalmanParams(), 2e5)
    rng = np.random.default_rng(1)
    errors = []
    for k in range(4000):
        true = 2e5 + 1e5 * k * 1e-3  # 100 kPa/s
        p, rate = f.update(true + 500.0 * rng.standard_normal())
        if k > 2000:
            errors.append(p - true)
    assert abs(np.mean(errors)) < 30.0
    assert np.std(errors) < 0.5 * 500.0
    assert rate == pytest.approx(1e5, rel=0.05)


def test_non_finite_measurement_only_predicts() -> None:
    f = PressureKalman(1e-3, KalmanParams(), 2e5)
    for _ in range(10):
        f.update(2e5)
    p, rate = f.update(float('nan'))
    assert math.isfinite(p) and math.isfinite(rate)
    assert p == pytest.approx(2e5, abs=50)


def test_model_driven_filter_equals_filterpy_with_a_control_input() -> None:
    """x = [p, d] with the model's rate f a known input: filterpy's predict(u) with B = [T, 0]^T."""
    params = KalmanParams(process_noise_pa_per_s2=1e6, model_input=True)
    t = 1e-3
    ours = PressureKalman(t, params, 3e5)
    kf = KalmanFilter(dim_x=2, dim_z=1, dim_u=1)
    a, bqb, c, r = model_matrices(t, params)
    kf.F, kf.Q, kf.H, kf.R, kf.B = a, bqb, c, r, np.array([[t], [0.0]])
    kf.x = np.array([[3e5], [0.0]])
    kf.P = np.diag([params.initial_pressure_std_pa**2, params.initial_rate_std_pa_per_s**2])
    rng = np.random.default_rng(2)
    f = 0.0
    for k in range(2000):
        z = 3e5 + 4e4 * math.sin(k * 1e-3 * 3.0) + 500.0 * rng.standard_normal()
        p, rate = ours.update(z, f)
        kf.predict(u=np.array([[f]]))
        kf.update(np.array([[z]]))
        assert p == pytest.approx(kf.x[0, 0], rel=1e-12, abs=1e-6)
        assert rate == pytest.approx(f + kf.x[1, 0], rel=1e-9, abs=1e-6)  # the rate is f + d
        f = 1.2e5 * math.cos((k + 1) * 1e-3 * 3.0)  # the next period's input, not the true rate


def test_an_exact_model_lets_the_filter_trust_it_and_pass_less_noise() -> None:
    """A pressure that moves exactly as the input says, 60 kPa/s steps each way: with the model the
    filter may use a small w and still follow every step without lag; without it the same w lags
    the steps by kPa, and the w that does not lag passes several times the noise."""
    t, sigma = 1e-3, 500.0
    rng = np.random.default_rng(3)
    rates = np.repeat(rng.choice([-6e4, 0.0, 6e4], size=40), 100)
    true = 3e5 + np.concatenate([[0.0], np.cumsum(rates[:-1] * t)])
    z = true + sigma * rng.standard_normal(true.size)

    def errors(params: KalmanParams, with_input: bool) -> np.ndarray:
        kf = PressureKalman(t, params, z[0])
        out = [kf.update(z[k], rates[k - 1] if with_input and k else 0.0)[0] for k in range(true.size)]
        return (np.array(out) - true)[500:]

    model = errors(KalmanParams(process_noise_pa_per_s2=1e4, model_input=True), True)
    slow = errors(KalmanParams(process_noise_pa_per_s2=1e4), False)
    quick = errors(KalmanParams(process_noise_pa_per_s2=3e6), False)
    assert np.max(np.abs(model)) < 0.5 * sigma
    assert np.max(np.abs(slow)) > 4.0 * sigma  # the model-free filter with the same w lags
    assert np.std(model) < 0.5 * np.std(quick)

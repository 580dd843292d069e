"""The metrics every figure of the docs passes through, against closed forms."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pneumatic_arc import strict_json
from pneumatic_arc.evaluation.metrics import STEADY_WINDOW_S, error_metrics, summarize, total_variation_per_s

T = 1e-3


def _time(duration_s: float) -> np.ndarray:
    return np.arange(round(duration_s / T)) * T


def test_a_sinusoidal_error_has_mean_two_a_over_pi_and_rms_a_over_root_two() -> None:
    # e = A sin(2 pi f t) over whole periods: mean |e| = 2A/pi, RMS = A/sqrt(2), max = A; sampled N
    # times a period (N even) the mean is exactly (2A/N) cot(pi/N), 1.3e-5 below 2A/pi at N = 500
    a, f = 3e3, 2.0
    t = _time(5.0)
    n = round(1.0 / (f * T))
    m = error_metrics(t, a * np.sin(2 * np.pi * f * t), start_s=0.0)
    assert m.mean_abs_error_pa == pytest.approx(2 * a / (n * math.tan(math.pi / n)), rel=1e-12)
    assert m.mean_abs_error_pa == pytest.approx(2 * a / math.pi, rel=2e-5)
    assert m.rms_error_pa == pytest.approx(a / math.sqrt(2), rel=1e-9)
    assert m.max_abs_error_pa == pytest.approx(a, rel=1e-5)
    assert m.steady_state_error_pa is None


def test_the_window_starts_at_start_s_inclusive_and_ends_before_end_s() -> None:
    t = _time(1.0)
    e = np.where(t < 0.3, 1e6, 10.0)  # a huge error before the window, never counted
    e[700:] = 20.0
    m = error_metrics(t, e, start_s=0.3, end_s=0.7)
    assert (m.max_abs_error_pa, m.mean_abs_error_pa) == (10.0, 10.0)
    # t = 0.3 s itself is inside; t = 0.7 s is not
    e[300] = 15.0
    e[699] = 15.0
    assert error_metrics(t, e, start_s=0.3, end_s=0.7).max_abs_error_pa == 15.0
    e[299] = e[700] = 1e9
    assert error_metrics(t, e, start_s=0.3, end_s=0.7).max_abs_error_pa == 15.0


def test_the_steady_state_error_is_the_mean_over_the_last_two_seconds() -> None:
    t = _time(6.0)
    e = np.where(t > t[-1] - STEADY_WINDOW_S, -40.0, 500.0)  # settles to a constant 40 Pa below
    m = error_metrics(t, e, start_s=1.0, steady=True)
    assert m.steady_state_error_pa == 40.0
    assert m.max_abs_error_pa == 500.0


def test_missing_samples_are_left_out_and_an_empty_window_is_null_in_json() -> None:
    t = _time(1.0)
    e = np.full_like(t, 100.0)
    e[::2] = np.nan  # a real-time bag: every other period without a measurement
    assert error_metrics(t, e, start_s=0.0).mean_abs_error_pa == 100.0
    empty = error_metrics(t, np.full_like(t, np.nan), start_s=0.0)
    assert all(math.isnan(v) for v in (empty.max_abs_error_pa, empty.mean_abs_error_pa, empty.rms_error_pa))
    assert set(strict_json.loads(strict_json.dumps(empty.as_dict())).values()) == {None}


def test_the_total_variation_of_a_ramp_is_its_slope_and_of_a_square_wave_two_a_per_half_period() -> None:
    t = _time(4.0)
    assert total_variation_per_s(t, 5.0 + 0.75 * t, start_s=1.0) == pytest.approx(0.75, rel=1e-9)
    assert total_variation_per_s(t, 5.0 - 0.75 * t, start_s=1.0) == pytest.approx(0.75, rel=1e-9)
    # a square wave of amplitude A and frequency f jumps 2A twice a period: TV = 4 A f (per second)
    amplitude, f = 0.5, 5.0
    square = 5.0 + amplitude * np.sign(np.sin(2 * np.pi * f * (t + T / 2)))
    tv = total_variation_per_s(t, square, start_s=0.0)
    span = t[-1] - t[0]
    # the window holds floor(2 f span) of the jumps (at t = 0.1, 0.2, ... 3.9 s here): TV -> 4 A f
    assert tv == pytest.approx(2 * amplitude * math.floor(2 * f * span) / span, rel=1e-12)
    assert tv == pytest.approx(4 * amplitude * f, rel=0.03)
    # a period without a command adds nothing; a window of one sample has no variation
    held = square.copy()
    held[1::2] = np.nan
    assert total_variation_per_s(t, held, start_s=0.0) * (t[-2] - t[0]) == pytest.approx(tv * span, rel=1e-12)
    assert math.isnan(total_variation_per_s(t, square, start_s=3.9995))


def _series(t: np.ndarray, *, truth: bool) -> dict[str, np.ndarray]:
    desired = 5e5 + 1e5 * np.sin(2 * np.pi * t)
    x = 0.1 * np.clip(t - 1.0, 0.0, 1.0)
    nan = np.full_like(t, np.nan)
    return {'time_s': t, 'p_b_desired_pa': desired, 'p_b_measured_pa': desired + 200.0,
            'p_b_true_pa': desired - 50.0 if truth else nan, 'u_b_v': 5.0 + 0.1 * t,
            'saturated': (t > 3.0).astype(float), 'x_true_m': x if truth else nan,
            'x_measured_m': x + 0.01}


def test_summarize_names_every_window_and_a_rig_without_truth_has_none() -> None:
    t = _time(4.0)
    s = summarize(_series(t, truth=True), start_s=1.0, steady=False, motion=(1.0, 2.5))
    assert s['measured']['mean_abs_error_pa'] == pytest.approx(200.0)  # type: ignore[index]
    assert s['true']['max_abs_error_pa'] == pytest.approx(50.0)  # type: ignore[index]
    assert s['control_tv_v_per_s'] == pytest.approx(0.1)
    assert s['saturated_fraction'] == pytest.approx(1.0 / 3.0, abs=1e-3)
    assert s['travel_achieved_m'] == pytest.approx(0.1)
    rig = summarize(_series(t, truth=False), start_s=1.0, steady=True, motion=(1.0, 2.5))
    assert rig['true'] is None
    assert rig['travel_achieved_m'] == pytest.approx(0.1)  # from the measured position, offset and all
    assert strict_json.loads(strict_json.dumps(rig))['true'] is None


def test_strict_json_writes_null_for_every_non_finite_number_and_the_strict_reader_refuses_nan() -> None:
    value = {'a': float('nan'), 'b': [np.float64('inf'), -np.inf, 1.5], 'c': np.array([1.0, np.nan]),
             'd': np.int64(3), 'e': (np.bool_(True), 'text')}
    assert strict_json.loads(strict_json.dumps(value)) == {'a': None, 'b': [None, None, 1.5], 'c': [1.0, None],
                                                           'd': 3, 'e': [True, 'text']}
    with pytest.raises(ValueError, match='not JSON'):
        strict_json.loads('{"a": NaN}')

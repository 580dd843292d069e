"""The integrators' error schedule psi(e) (control/error_schedule.py, docs/equations.md)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from plant_sim.param_spec import ParameterError
from pneumatic_arc.control.arc import ArcParams
from pneumatic_arc.control.error_schedule import scheduled
from pneumatic_arc.control.pid import PidController, PidParams

ratios = st.floats(1e-3, 1.0)
scales = st.floats(1.0, 1e5)
errors = st.floats(-1e6, 1e6)


@settings(deadline=None)
@given(errors, ratios, scales)
def test_psi_is_odd_is_the_error_outside_the_scale_and_rho_times_it_deep_inside(e: float, rho: float,
                                                                                 scale: float) -> None:
    assert scheduled(-e, rho, scale) == -scheduled(e, rho, scale)
    if abs(e) >= scale:
        assert scheduled(e, rho, scale) == pytest.approx(e, rel=1e-12)
    small = 1e-6 * scale
    assert scheduled(small, rho, scale) == pytest.approx(rho * small, rel=1e-7)
    assert scheduled(e, 1.0, scale) == e


@settings(deadline=None, max_examples=30)
@given(ratios, scales)
def test_psi_is_continuous_and_strictly_increasing_so_its_only_zero_is_zero(rho: float, scale: float) -> None:
    e = np.linspace(-3.0 * scale, 3.0 * scale, 2001)
    psi = np.array([scheduled(v, rho, scale) for v in e])
    assert np.all(np.diff(psi) > 0.0)
    assert np.max(np.abs(np.diff(psi))) <= 3.0 * (e[1] - e[0])  # slope 3 - 2 rho at most: no jump
    assert scheduled(0.0, rho, scale) == 0.0 and np.array_equal(np.sign(psi), np.sign(e))


def test_the_seed_lyapunov_function_with_psi_falls_and_a_constant_disturbance_is_removed() -> None:
    """e' = -k e - (d_hat - d), d_hat' = Gamma psi(e) from a large error: V = Psi(e) + (d_hat - d)^2/(2 Gamma)
    never rises (V' = -k e psi(e)), and e and d_hat - d go to zero, with rho = 0.1 as with rho = 1."""
    k, gamma, d, scale = 15.0, 1600.0, 5000.0, 1000.0
    for rho in (1.0, 0.1):
        def rhs(_t: float, y: np.ndarray, rho: float = rho) -> list[float]:
            e, d_hat = y
            return [-k * e - (d_hat - d), gamma * scheduled(e, rho, scale)]

        sol = solve_ivp(rhs, (0.0, 30.0), [4000.0, 0.0], max_step=1e-3, rtol=1e-9, atol=1e-9)
        e, d_hat = sol.y
        grid = np.linspace(0.0, 5.0 * scale, 20001)
        psi_grid = np.array([scheduled(v, rho, scale) for v in grid])
        big_psi = np.concatenate([[0.0], np.cumsum(0.5 * (psi_grid[1:] + psi_grid[:-1]) * np.diff(grid))])
        v = np.interp(np.abs(e), grid, big_psi) + (d_hat - d) ** 2 / (2.0 * gamma)
        assert np.all(np.diff(v) <= 1e-6 * v[0])
        assert abs(e[-1]) < 1.0 and abs(d_hat[-1] - d) < 20.0


def test_the_small_signal_noise_bandwidth_takes_rho_times_the_adaptation() -> None:
    seed = ArcParams(k_p_per_s=15.0, k_s1_pa_per_s=0.0, gamma_d_per_s=1600.0)
    slow = ArcParams(k_p_per_s=15.0, k_s1_pa_per_s=0.0, gamma_d_per_s=1600.0, gamma_d_small_error_ratio=0.1)
    assert seed.noise_bandwidth_hz() == pytest.approx((15.0**2 + 1600.0) / 60.0)
    assert slow.noise_bandwidth_hz() == pytest.approx((15.0**2 + 160.0) / 60.0)


def test_pid_integrates_psi_of_its_error_in_kpa() -> None:
    """Inside the scale the I term grows rho times as fast, outside at its full rate (error in kPa)."""
    period = 1e-3
    for error_pa, factor in ((100.0, 0.1 + 0.9 * 0.1**2), (3000.0, 1.0)):
        pid = PidController(PidParams(p=0.0, d=0.0, i=2.0, i_small_error_ratio=0.1, i_error_scale_pa=1000.0,
                                      antiwindup_strategy='none'), period)
        first = pid.step(3e5, 3e5 + error_pa)
        second = pid.step(3e5, 3e5 + error_pa)
        assert second.i_term_v - first.i_term_v == pytest.approx(period * 2.0 * error_pa / 1000.0 * factor)


def test_a_ratio_outside_0_1_or_a_scale_not_positive_is_refused() -> None:
    for bad in ({'gamma_d_small_error_ratio': 0.0}, {'gamma_d_small_error_ratio': 1.5},
                {'gamma_d_error_scale_pa': 0.0}):
        with pytest.raises(ParameterError):
            ArcParams(**bad)  # type: ignore[arg-type]
    with pytest.raises(ParameterError):
        PidParams(i_small_error_ratio=-0.1)

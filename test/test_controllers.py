"""ARC, its least squares and the PID: closed-form single steps, bounds, bad inputs, anti-windup."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from plant_sim import PlantParams
from plant_sim.param_spec import ParameterError
from pneumatic_arc.control.arc import ArcController, ArcParams
from pneumatic_arc.control.area_map import AreaMap
from pneumatic_arc.control.chamber_model import ChamberModel
from pneumatic_arc.control.flow_model import FlowModelParams
from pneumatic_arc.control.pid import PidController, PidParams
from pneumatic_arc.control.rls import ProjectedLeastSquares

ROOT = Path(__file__).resolve().parents[1]
AREA_MAP = AreaMap.load(ROOT / 'config' / 'valve_area_map.yaml')
CHAMBER = ChamberModel.from_plant(PlantParams())


def arc(**overrides: object) -> ArcController:
    return ArcController(ArcParams(**overrides), CHAMBER, AREA_MAP, FlowModelParams(), 1e-3)  # type: ignore[arg-type]


def test_arc_flow_terms_match_eq_9_to_12() -> None:
    c = arc(adapt_cq=False, gamma_d_per_s=0.0)
    x, v, p_b, p_d, dp_d = 0.1, 0.05, 3.1e5, 3.0e5, 2e4
    out = c.step(p_b, 5.5e5, x, v, p_d, dp_d)
    rt = 287.0 * 293.15
    vb = CHAMBER.dead_volume_m3 + CHAMBER.piston_area_m2 * (CHAMBER.stroke_m - x)
    assert out.q_mda_kg_per_s == pytest.approx(-1.2 * p_b * CHAMBER.piston_area_m2 * v / rt + vb / rt * dp_d)
    assert out.q_mds1_kg_per_s == pytest.approx(-40.0 * 1e4 * vb / rt)
    assert out.q_mds2_kg_per_s == pytest.approx(-2e4 * 1.0 * vb / rt)  # e/eta = 5 saturates
    assert out.q_md_kg_per_s == pytest.approx(out.q_mda_kg_per_s + out.q_mds1_kg_per_s + out.q_mds2_kg_per_s)
    assert out.voltage_v < 5.0  # too much pressure: discharge


def ramp_with_flow_error(delta: float, rate_pa_per_s: float, gains: dict[str, float],
                         steps: int = 5000) -> tuple[np.ndarray, ArcParams]:
    """ARC's Step 1 on a fixed chamber B that receives (1 + delta) times the flow ARC asks for
    (a C_q off by the fraction delta, no adaptation), following p_bd = p0 + rate t: the errors."""
    prm = ArcParams(adapt_cq=False, gamma_d_per_s=0.0, **gains)  # type: ignore[arg-type]
    period = 1e-4
    c = ArcController(prm, CHAMBER, AREA_MAP, FlowModelParams(), period)
    rt_v = FlowModelParams().gas_constant_j_per_kg_k * CHAMBER.supply_temperature_k / CHAMBER.volume_b_m3(0.0)
    p_b, errors = 2.0e5, []
    for k in range(steps):
        p_d = 2.0e5 + rate_pa_per_s * k * period
        out = c.step(p_b, 6e5, 0.0, 0.0, p_d, rate_pa_per_s)
        errors.append(p_b - p_d)
        p_b += period * (1.0 + delta) * out.q_md_kg_per_s * rt_v  # dp_b/dt = R T_s / V_b q_m, q_m = (1+delta) q_md
    return np.array(errors), prm


@pytest.mark.parametrize('delta', [-0.25, 0.25])
@pytest.mark.parametrize('rate', [2e5, 1.4e6, 3e6])
def test_the_scaled_robust_gain_holds_a_flow_error_inside_the_bound_of_its_derivation(delta: float,
                                                                                      rate: float) -> None:
    """docs/equations.md: e' = delta r - (1 + delta)(k_p e + h sat(e/eta)), h = k_s1 + delta_b/(1-delta_b)|r|;
    in the boundary layer e settles at delta r / ((1 + delta)(k_p + h/eta)), and for |delta| <= delta_b
    it never leaves |e| <= delta_b |r| / ((1 - delta_b)(k_p + h/eta)) < eta, however fast the ramp."""
    gains = {'k_p_per_s': 10.0, 'k_s1_pa_per_s': 7e5, 'eta_pa': 2e4, 'flow_error_bound': 0.25}
    e, prm = ramp_with_flow_error(delta, rate, gains)
    h = prm.k_s1_pa_per_s + prm.flow_error_bound / (1 - prm.flow_error_bound) * rate
    settled = delta * rate / ((1 + delta) * (prm.k_p_per_s + h / prm.eta_pa))
    bound = prm.flow_error_bound * rate / ((1 - prm.flow_error_bound) * (prm.k_p_per_s + h / prm.eta_pa))
    assert e[-1] == pytest.approx(settled, rel=1e-6)
    assert np.max(np.abs(e)) <= bound * (1 + 1e-9) < prm.eta_pa
    # the seed's constant gain: the same flow error settles farther out; on the fastest ramp with too
    # little flow, out of the layer, where e' = 0 gives e = (delta r + (1 + delta) k_s1) / ((1 + delta) k_p)
    unscaled, _ = ramp_with_flow_error(delta, rate, {**gains, 'flow_error_bound': 0.0}, 20000)  # 15 time constants
    assert abs(unscaled[-1]) > abs(e[-1])
    if rate == 3e6 and delta < 0:
        outside = (delta * rate + (1 + delta) * prm.k_s1_pa_per_s) / ((1 + delta) * prm.k_p_per_s)
        assert unscaled[-1] == pytest.approx(outside, rel=1e-5) and abs(outside) > prm.eta_pa


@pytest.mark.parametrize(('k_p', 'gamma'), [(14.9, 1662.0), (40.0, 600.0), (10.0, 200.0)])
def test_the_noise_bandwidth_is_what_the_linearised_loop_passes_of_white_sensor_noise(k_p: float,
                                                                                     gamma: float) -> None:
    """B = (k^2 + Gamma_1)/(4k) (docs/equations.md) against the integral of |T|^2 done numerically, and
    against the loop itself: e' = -k (e + n) - d_hat, d_hat' = Gamma_1 (e + n) stepped at 0.1 ms on
    seeded white noise n, whose true error's variance is then 2 sigma^2 T_s B."""
    from scipy.integrate import quad
    from scipy.signal import lfilter, ss2tf

    params = ArcParams(k_p_per_s=k_p, k_s1_pa_per_s=0.0, gamma_d_per_s=gamma)
    band = params.noise_bandwidth_hz()

    def gain2(f_hz: float) -> float:
        s = 2j * math.pi * f_hz
        return abs((k_p * s + gamma) / (s * s + k_p * s + gamma)) ** 2

    assert quad(gain2, 0.0, np.inf, limit=500)[0] == pytest.approx(band, rel=1e-6)
    step, sigma, steps = 1e-4, 500.0, 4_000_000
    noise = np.random.default_rng(7).normal(0.0, sigma, steps)
    # [error, d_hat] <- A [error, d_hat] + B n, the two laws above with measured = error + n, as a filter
    a = np.array([[1.0 - step * k_p, -step], [step * gamma, 1.0]])
    b = np.array([[-step * k_p], [step * gamma]])
    num, den = ss2tf(a, b, np.array([[1.0, 0.0]]), np.array([[0.0]]))
    e = lfilter(num[0], den, noise)
    settle = int(10.0 / min(k_p, gamma / k_p) / step)
    assert np.var(e[settle:]) == pytest.approx(2.0 * sigma**2 * step * band, rel=0.08)


def test_step3_voltage_delivers_the_desired_flow_in_the_model() -> None:
    c = arc(adapt_cq=False)
    out = c.step(3e5, 5.5e5, 0.2, 0.0, 3e5, 5e4)
    assert not out.saturated
    from pneumatic_arc.control.flow_model import path_gain
    g_in, _ = path_gain(5.5e5, 3e5, 293.15, FlowModelParams())
    g_out, _ = path_gain(3e5, 101325.0, 293.15, FlowModelParams())
    a_in, a_out = AREA_MAP.areas(out.voltage_v)
    assert 1.4 * a_in * g_in - 1.0 * a_out * g_out == pytest.approx(out.q_md_kg_per_s, rel=1e-6)


def test_saturation_is_reported_as_a_plain_bool() -> None:
    out = arc(adapt_cq=False).step(2e5, 5.5e5, 0.2, 0.0, 3e5, 5e7)  # asks far more flow than the valve has
    assert out.saturated is True and out.voltage_v == 10.0


def test_disturbance_estimate_integrates_the_error_and_respects_its_bound() -> None:
    c = arc(gamma_d_per_s=100.0, d_p0_max_pa_per_s=5e3, adapt_cq=False)
    c.step(3.01e5, 5.5e5, 0.2, 0.0, 3e5, 0.0)
    assert c.d_p0_hat == pytest.approx(1e-3 * 100.0 * 1e3)
    for _ in range(1000):
        c.step(3.5e5, 5.5e5, 0.2, 0.0, 3e5, 0.0)
    assert c.d_p0_hat == 5e3


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.floats(allow_nan=True, allow_infinity=True), st.floats(-1e7, 2e6),
                          st.floats(-1.0, 1.0), st.floats(-5.0, 5.0)), min_size=1, max_size=30))
def test_arc_never_commands_outside_0_10_v_or_nan_and_estimates_stay_bounded(
        inputs: list[tuple[float, float, float, float]]) -> None:
    c = arc()
    lower, upper = c.rls.lower, c.rls.upper
    for p_b, p_s, x, v in inputs:
        out = c.step(p_b, p_s, x, v, 3e5, 1e4)
        assert 0.0 <= out.voltage_v <= 10.0
        assert type(out.voltage_v) is float and type(out.saturated) is bool  # what the ROS message accepts
        assert np.all(c.rls.beta >= lower) and np.all(c.rls.beta <= upper)
        assert abs(c.d_p0_hat) <= c.params.d_p0_max_pa_per_s
        assert math.isfinite(c.d_p0_hat)


def test_least_squares_recovers_coefficients_under_excitation() -> None:
    truth = np.array([0.9, -0.2, 0.1])
    est = ProjectedLeastSquares(np.array([1.0, 0.0, 0.0]), np.array([0.5, -1.0, -1.0]), np.array([1.5, 1.0, 1.0]),
                                initial_gain=100.0, forgetting_per_s=0.5, normalisation=1.0, gain_limit=1e4)
    rng = np.random.default_rng(0)
    for _ in range(20000):
        pr = rng.uniform(0.2, 0.9)
        phi = rng.uniform(0.5, 1.5) * np.array([1.0, pr, pr * pr])
        est.update(phi, float(phi @ truth), 1e-2)
    assert est.beta == pytest.approx(truth, abs=1e-3)


def test_least_squares_projection_keeps_the_box() -> None:
    est = ProjectedLeastSquares(np.array([1.0]), np.array([0.8]), np.array([1.2]), initial_gain=100.0,
                                forgetting_per_s=0.0, normalisation=0.0, gain_limit=1e9)
    for _ in range(100):
        est.update(np.array([1.0]), 5.0, 1e-2)  # truth 5 lies outside the bounds
    assert est.beta[0] == 1.2


def test_pid_back_calculation_limits_windup() -> None:
    free = PidController(PidParams(p=0.0, i=1.0, d=0.0, antiwindup_strategy='none', i_clamp_max=10.0), 1e-3)
    back = PidController(PidParams(p=0.0, i=1.0, d=0.0, antiwindup_strategy='back_calculation',
                                   i_clamp_max=10.0, tracking_time_constant=0.005), 1e-3)
    for _ in range(2000):  # 100 kPa error for 2 s saturates the output at 10 V
        free.step(2e5, 3e5)
        back.step(2e5, 3e5)
    assert free.integral_v == 10.0  # only the clamp stopped it
    # back-calculation settles where i e = (unsat - u)/T_t: I = (u_max - u_bias) + i e T_t = 5 + 100 * 0.005
    assert back.integral_v == pytest.approx(5.5, abs=1e-3)
    def steps_to_leave_saturation(c: PidController) -> int:
        for k in range(5000):  # the error reverses to -5 kPa
            if c.step(3.05e5, 3e5).voltage_v < 10.0:
                return k
        return 5000

    assert steps_to_leave_saturation(back) < 150 < steps_to_leave_saturation(free)


def test_pid_conditional_integration_freezes_while_saturated() -> None:
    c = PidController(PidParams(p=1.0, i=1.0, d=0.0, antiwindup_strategy='conditional_integration'), 1e-3)
    for _ in range(100):
        out = c.step(2e5, 3e5)
    assert out.saturated and c.integral_v == 0.0


def test_pid_derivative_is_filtered() -> None:
    c = PidController(PidParams(p=0.0, i=0.0, d=0.01, derivative_filter_time_constant_s=0.01), 1e-3)
    c.step(3e5, 3e5)
    first = c.step(3e5 - 1e4, 3e5)  # 10 kPa step in error
    assert first.d_term_v == pytest.approx(0.01 * 10.0 * (1 - math.exp(-0.1)) / 1e-3)


def test_inconsistent_pid_limits_are_refused() -> None:
    with pytest.raises(ParameterError, match='i_clamp_min'):
        PidParams(i_clamp_min=2.0, i_clamp_max=1.0)
    with pytest.raises(ParameterError, match='antiwindup_strategy'):
        PidParams(antiwindup_strategy='magic')
    with pytest.raises(ParameterError, match='cq_lower'):
        ArcParams(cq_lower='1.1 0 0')


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.floats(allow_nan=True, allow_infinity=True),
                          st.floats(allow_nan=True, allow_infinity=True)), min_size=1, max_size=40))
def test_pid_and_kalman_never_emit_nan_or_leave_0_10_v(inputs: list[tuple[float, float]]) -> None:
    from pneumatic_arc.estimation.kalman import KalmanParams, PressureKalman

    pid = PidController(PidParams(), 1e-3)
    kalman = PressureKalman(1e-3, KalmanParams(), 3e5)
    for measured, desired in inputs:
        out = pid.step(measured, desired)
        assert 0.0 <= out.voltage_v <= 10.0 and math.isfinite(out.voltage_v)
        assert math.isfinite(pid.integral_v)
        p, rate = kalman.update(measured)  # whatever the sensor says, 1e308 and 5e-324 included
        assert math.isfinite(p) and math.isfinite(rate)
        assert kalman.rejected == (not 1e3 <= measured <= 1e7)
    # and it recovers: half a second of a steady, noise-free 400 kPa and the estimate is there
    for _ in range(500):
        p, rate = kalman.update(4e5)
    assert p == pytest.approx(4e5, abs=50.0) and abs(rate) < 1e3
    assert all(math.isfinite(v) for v in (kalman.p00, kalman.p01, kalman.p11))


def test_one_wild_reading_does_not_poison_the_kalman_filter() -> None:
    """1e308 after normal samples would give (3.1e307, inf) and then NaN for ever; a reading no
    absolute sensor can give is skipped, and the filter goes on as if that sample were missing."""
    from pneumatic_arc.estimation.kalman import KalmanParams, PressureKalman

    clean, wild = PressureKalman(1e-3, KalmanParams(), 3e5), PressureKalman(1e-3, KalmanParams(), 3e5)
    readings = [3e5 + 100.0 * k for k in range(20)]
    for k, z in enumerate(readings):
        clean.update(z if k != 10 else float('nan'))
        wild.update(z if k != 10 else 1e308)
        assert wild.rejected == (k == 10)
    assert (wild.pressure_pa, wild.rate_pa_per_s, wild.covariance) == (clean.pressure_pa, clean.rate_pa_per_s,
                                                                       clean.covariance)
    for bad in (-1.0, 0.0, 5e-324, 999.0, 1.0e7 + 1.0, float('inf')):
        before = (wild.pressure_pa + 1e-3 * wild.rate_pa_per_s, wild.rate_pa_per_s)
        assert wild.update(bad) == pytest.approx(before) and wild.rejected


def test_the_kalman_filter_recovers_after_ten_seconds_of_a_dead_sensor() -> None:
    """A pressure ramp, then 10 s of NaN (a cut cable: predict only, the state drifts with its last rate
    and the covariance grows), then the sensor back: the estimate locks on again within a few periods."""
    from pneumatic_arc.estimation.kalman import KalmanParams, PressureKalman

    kf = PressureKalman(1e-3, KalmanParams(), 3e5)
    for k in range(500):
        kf.update(3e5 + 1e2 * k)  # 100 kPa/s
    for _ in range(10_000):
        kf.update(float('nan'))
        assert kf.rejected
    assert math.isfinite(kf.pressure_pa) and math.isfinite(kf.p00) and kf.p00 > 1e6  # it knows it does not know
    errors = [abs(kf.update(4.5e5)[0] - 4.5e5) for _ in range(20)]
    assert errors[0] < 1e3 and errors[-1] < 50.0, errors

"""Valve A's closed-loop controllers and what they stand on: the carriage's filter, the stiffness, the shared parts."""

from __future__ import annotations

import dataclasses
import math
import os
import subprocess
import sys
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter

from plant_sim.param_spec import ParameterError
from plant_sim.params import PlantParams
from pneumatic_arc.control import arc as arc_law
from pneumatic_arc.control import motion_arc, motion_pid, stiffness
from pneumatic_arc.control import period_inputs as pi
from pneumatic_arc.control.area_map import AreaMap
from pneumatic_arc.control.chamber_model import ChamberModel
from pneumatic_arc.estimation import products
from pneumatic_arc.estimation.carriage_kalman import CarriageKalman, model_matrices
from pneumatic_arc.experiment import config, runner, scenario

ROOT = Path(__file__).resolve().parents[1]
CHAMBER = ChamberModel.from_plant(PlantParams())
LIMITS = (0.01, 0.49)


def test_the_carriage_filter_equals_filterpy() -> None:
    t, sx, sv, sj = 1e-3, 5e-6, 1e-3, 200.0
    ours = CarriageKalman(t, sx, sv, sj, 0.15, 0.0)
    kf = KalmanFilter(dim_x=3, dim_z=2)
    kf.F, kf.Q, kf.H, kf.R = model_matrices(t, sj, sx, sv)
    kf.x = ours.state[:3].reshape(3, 1).copy()
    kf.P = ours.state[3:12].reshape(3, 3).copy()
    rng = np.random.default_rng(0)
    for k in range(3000):
        x_true = 0.15 + 0.1 * math.sin(k * t * math.pi)
        v_true = 0.1 * math.pi * math.cos(k * t * math.pi)
        z = (x_true + sx * rng.standard_normal(), v_true + sv * rng.standard_normal())
        x, v, a = ours.update(*z)
        kf.predict()
        kf.update(np.array([[z[0]], [z[1]]]))
        # filterpy updates P in the Joseph form, equal to (I - K C) P in exact arithmetic
        assert (x, v, a) == pytest.approx(tuple(kf.x.ravel()), rel=1e-7, abs=1e-12)
    # a reading that is not finite is skipped: the estimate moves by the model alone
    before = ours.state[:3].copy()
    ours.update(math.nan, 0.0)
    np.testing.assert_allclose(ours.state[:3], model_matrices(t, sj, sx, sv)[0] @ before, rtol=1e-12)


ALLOCATIONS_PER_UPDATE = """
from numba import njit
from numba.core.runtime import rtsys
from pneumatic_arc.estimation import carriage_kalman as ck

@njit
def run(s, c, n):
    for k in range(n):
        ck.update_carriage(s, c, 0.15 + 1e-6 * k, 0.01 if k % 7 else float('nan'))

s, c = ck.initial_state(0.15, 0.0), ck.constants(1e-3, 5e-6, 1e-3, 200.0)
run(s, c, 0)  # compiled, and numba's runtime started
counts = [rtsys.get_allocation_stats().alloc]
for n in (1, 1001):  # the call's own (its arguments') allocations are in both
    run(s, c, n)
    counts.append(rtsys.get_allocation_stats().alloc)
print((counts[2] - counts[1]) - (counts[1] - counts[0]))
"""


def test_the_carriage_filter_allocates_nothing_per_update() -> None:
    """Heap allocations counted by numba's runtime (NUMBA_NRT_STATS) over 1000 compiled updates, skipped
    readings among them: none (the matrices are tuples)."""
    env = {**os.environ, 'NUMBA_NRT_STATS': '1', 'PYTHONPATH': f'{ROOT}{os.pathsep}{os.environ.get("PYTHONPATH", "")}'}
    done = subprocess.run([sys.executable, '-c', ALLOCATIONS_PER_UPDATE], capture_output=True, text=True, env=env,
                          timeout=300, check=True)
    assert int(done.stdout.split()[-1]) == 0


def test_fma_rounds_once() -> None:
    """products.fma(a, b, c) is a b + c exactly, rounded once (Fraction arithmetic), where the product
    and the sum rounded apart differ from it."""
    rng = np.random.default_rng(5)
    differs = 0
    for _ in range(2000):
        a, b, c = (float(v) for v in rng.standard_normal(3) * 10.0 ** rng.integers(-8, 8, 3))
        exact = float(Fraction(a) * Fraction(b) + Fraction(c))
        assert products.fma(a, b, c) == exact
        differs += a * b + c != exact
    assert differs > 100


def test_the_stiffness_of_the_pressure_worked_out_is_the_one_asked_for() -> None:
    """k = n A^2 (p_a/V_a + p_b/V_b) at p_bd and p_a = p_bd + d is k_d, at several positions, and the rate
    is the pressure's change along a motion (central differences)."""
    area, v0, stroke, n = CHAMBER.piston_area_m2, CHAMBER.dead_volume_m3, CHAMBER.stroke_m, 1.2
    for x, d in ((0.05, 4e4), (0.25, -3e4), (0.45, 0.0)):
        p_b, _ = stiffness.pressure_for_stiffness(n, area, v0, stroke, 1500.0, 0.0, d, 0.0, x, 0.0, 0.0, 1e7)
        assert stiffness.stiffness_n_per_m(n, area, v0, stroke, p_b + d, p_b, x) == pytest.approx(1500.0, rel=1e-12)
    h, path = 1e-6, (lambda s: (1500.0 + 300.0 * s, 2e4 * s, 0.15 + 0.1 * s))  # k_d, d and x along s (1/s each)
    k, d, x = path(0.0)
    _, rate = stiffness.pressure_for_stiffness(n, area, v0, stroke, k, 300.0, d, 2e4, x, 0.1, 0.0, 1e7)
    ahead = stiffness.pressure_for_stiffness(n, area, v0, stroke, *path(h)[:1], 0.0, path(h)[1], 0.0, path(h)[2],
                                             0.0, 0.0, 1e7)[0]
    behind = stiffness.pressure_for_stiffness(n, area, v0, stroke, *path(-h)[:1], 0.0, path(-h)[1], 0.0, path(-h)[2],
                                              0.0, 0.0, 1e7)[0]
    assert rate == pytest.approx((ahead - behind) / (2 * h), rel=1e-6)
    held, held_rate = stiffness.pressure_for_stiffness(n, area, v0, stroke, 1e5, 0.0, 0.0, 0.0, 0.2, 0.0, 5e4, 6e5)
    assert (held, held_rate) == (6e5, 0.0)


def test_chamber_a_loop_is_chamber_bs_law_at_the_mirrored_position() -> None:
    """Step 3 of the motion ARC hands the seed's ARC chamber A at L - x and -x': chamber A's volume and
    its volume-change term are chamber B's there (V_a(x) = V_b(L - x)), so the same law writes both."""
    for x in (0.0, 0.1, 0.37, 0.5):
        assert CHAMBER.volume_a_m3(x) == pytest.approx(CHAMBER.volume_b_m3(CHAMBER.stroke_m - x), rel=1e-15)
    amap = AreaMap.load(config.DEFAULT_AREA_MAP)
    params = motion_arc.MotionArcParams(sliding_gain_n_s_per_m=0.0, robust_gain_n=0.0, position_gain_per_s=1.0,
                                        coupling_pa_per_m=0.0, pressure_lead_s=0.0)
    ctrl = motion_arc.MotionArcController(params, CHAMBER, amap, config.flow_model(), 1e-3, LIMITS)
    inp = pi.empty()
    inp[:pi.P_B] = 3.2e5, 3e5, 5.5e5, 0.2, 0.05
    inp[pi.P_B], inp[pi.DP_B], inp[pi.P_S], inp[pi.P_A], inp[pi.DP_A] = 3e5, 0.0, 5.5e5, 3.2e5, 0.0
    inp[pi.X], inp[pi.V], inp[pi.A] = 0.2, 0.05, 0.0
    inp[pi.X_D:pi.MOTION_ACTIVE + 1] = 0.2, 0.05, 0.0, 0.0, math.nan, 1.0
    out = ctrl.step(inp)
    # the seed's ARC on its own, given the p_ad and rate the motion law worked out, at L - x and -x'
    alone = arc_law.ArcController(params.pressure_params(), CHAMBER, amap, config.flow_model(), 1e-3)
    expected = alone.step(3.2e5, 5.5e5, CHAMBER.stroke_m - 0.2, -0.05, out[motion_arc.O_P_AD],
                          out[motion_arc.O_DP_AD])
    assert out[motion_arc.O_VOLTAGE] == expected.voltage_v
    # F_d = m a_r + b v_d + (F_c + F_s) S(v_f) + F_l with no error: the catalogue's friction at the start
    sign = math.tanh(0.05 / params.friction_smoothing_m_per_s)
    force = 60.0 * 0.05 + (20.0 + (30.0 - 20.0) * math.exp(-(0.05 / 0.01) ** 2)) * sign
    assert out[motion_arc.O_FORCE] == pytest.approx(force, rel=1e-12)
    assert out[motion_arc.O_P_AD] == pytest.approx(3e5 + force / CHAMBER.piston_area_m2, rel=1e-12)


def _rest_inputs(x: float, x_d: float) -> np.ndarray:
    inp = pi.empty()
    inp[:pi.P_B] = 3e5, 3e5, 5.5e5, x, 0.0
    inp[pi.P_B], inp[pi.DP_B], inp[pi.P_S], inp[pi.P_A], inp[pi.DP_A] = 3e5, 0.0, 5.5e5, 3e5, 0.0
    inp[pi.X], inp[pi.V], inp[pi.A] = x, 0.0, 0.0
    inp[pi.X_D:pi.MOTION_ACTIVE + 1] = x_d, 0.0, 0.0, 0.0, math.nan, 1.0
    return inp


@pytest.mark.parametrize('kind', ['motion_arc', 'motion_pid'])
def test_motion_complete_is_kept_and_the_reference_clamped(kind: str) -> None:
    """Complete once the position has been within the band of the reference at rest for complete_time_s, not
    before and not outside it; a reference past the software end positions is held at it and flagged."""
    from pneumatic_arc.control import registry

    spec = registry.spec(kind)
    params = spec.params(complete_band_m=20e-6, complete_time_s=0.01)
    ctx = registry.ControlContext(CHAMBER, AreaMap.load(config.DEFAULT_AREA_MAP), config.flow_model(), 1e-3, LIMITS)
    ctrl = spec.build(params, ctx)
    complete = {'motion_arc': motion_arc.O_COMPLETE, 'motion_pid': motion_pid.O_COMPLETE}[kind]
    clamped = {'motion_arc': motion_arc.O_CLAMPED, 'motion_pid': motion_pid.O_CLAMPED}[kind]
    flags = [ctrl.step(_rest_inputs(0.20001, 0.2))[complete] for _ in range(15)]
    assert flags[:9] == [0.0] * 9 and flags[10:] == [1.0] * 5  # 10 periods of 1 ms
    assert ctrl.step(_rest_inputs(0.20003, 0.2))[complete] == 0.0  # 30 µm: out of the band, at once
    out = ctrl.step(_rest_inputs(0.489, 0.495))
    assert out[clamped] == 1.0 and 0.0 <= out[0] <= 10.0
    error = {'motion_arc': motion_arc.O_ERROR, 'motion_pid': motion_pid.O_ERROR}[kind]
    assert out[error] == pytest.approx(0.489 - 0.49, abs=1e-12)  # the error to the limit, not to the reference


def test_the_motion_controllers_parameters_are_checked() -> None:
    with pytest.raises(ParameterError, match='mass_min_kg = 5 kg is above mass_max_kg = 2 kg'):
        motion_arc.MotionArcParams(mass_min_kg=5.0, mass_max_kg=2.0)
    with pytest.raises(ParameterError, match='MotionArcParams: pressure_need cq_lower <= cq_initial'):
        motion_arc.MotionArcParams(pressure_cq_initial='2.0 0.0 0.0')
    with pytest.raises(ParameterError, match='u_clamp_min = 6 V must be below u_clamp_max = 5 V'):
        motion_pid.MotionPidParams(u_clamp_min=6.0, u_clamp_max=5.0)


@pytest.mark.parametrize('kind', ['motion_arc', 'motion_pid'])
def test_compiled_loop_equals_the_interpreted_loop_with_closed_loop_motion(kind: str) -> None:
    """Every column, bit for bit, for a closed-loop motion (the sine, the moves) and for the stiffness
    pairing: the compiled loop and the Python loop step the same functions in the same order."""
    for name, seconds in (('motion_sine', 2.5), ('motion_points', 2.0), ('motion_stiffness', 1.5)):
        sc = dataclasses.replace(scenario.load(ROOT / 'config' / 'scenarios' / f'{name}.yaml'), duration_s=seconds)
        compiled = runner.run(sc, 'arc', motion=kind)
        interpreted = runner.run(sc, 'arc', motion=kind, compiled=False)
        for column in runner.COLUMNS:
            np.testing.assert_array_equal(compiled.data[column], interpreted.data[column], err_msg=f'{name} {column}')
        assert np.all((compiled.data['u_a_v'] >= 0.0) & (compiled.data['u_a_v'] <= 10.0))
        assert np.isfinite(compiled.data['x_error_m']).all()


def _true_errors(name: str, motion: str) -> tuple[np.ndarray, np.ndarray, runner.RunResult]:
    """|x - x_d| and |p_b - p_bd| on the simulator's truth and the sensor, from metrics.start_s, of a shipped run."""
    sc = scenario.load(ROOT / 'config' / 'scenarios' / f'{name}.yaml')
    result = runner.run(sc, 'arc', config=config.load_session('arc', motion), motion=motion)
    d = result.data
    window = d['time_s'] >= sc.metrics_start_s
    x_error = np.abs(d['x_true_m'] - d['x_desired_m'])[window]
    return x_error, np.abs(d['p_b_measured_pa'] - d['p_b_desired_pa'])[window], result


def test_the_shipped_motion_gains_meet_the_sine_aims_and_keep_chamber_bs() -> None:
    """motion_sine, seed 1, true position: the motion ARC's max |e_x| <= 1.0 mm and mean <= 0.3 mm, the comparator's
    max at least twice the ARC's; chamber B's measured error within its aims (max 3.0 kPa, mean 0.5 kPa) while the
    carriage moves in closed loop, on both scenarios. Read off the run's arrays, not the metrics module."""
    arc_x, arc_p, _ = _true_errors('motion_sine', 'motion_arc')
    pid_x, _, _ = _true_errors('motion_sine', 'motion_pid')
    assert arc_x.max() <= 1.0e-3 and arc_x.mean() <= 0.3e-3
    assert pid_x.max() >= 2.0 * arc_x.max()
    _, points_p, _ = _true_errors('motion_points', 'motion_arc')
    for p in (arc_p, points_p):
        assert p.max() <= 3.0e3 and p.mean() <= 0.5e3


def test_the_shipped_motion_arc_stops_each_move_without_overshoot_or_hunting() -> None:
    """motion_points, seed 1, true position: after each move's reference stops, the carriage passes the target by at
    most 0.5 mm, and from 0.3 s after the stop to the dwell's end it moves by at most 20 µm peak to peak."""
    sc = scenario.load(ROOT / 'config' / 'scenarios' / 'motion_points.yaml')
    _, _, result = _true_errors('motion_points', 'motion_arc')
    d = result.data
    t, x, x_d = d['time_s'], d['x_true_m'], d['x_desired_m']
    position, after = sc.plant.initial_position_m, sc.motion_spec['start_s']
    at_rest = np.abs(np.diff(x_d, prepend=x_d[0])) == 0.0
    for move in sc.motion_spec['moves']:
        target = move['target_m']
        # the stretch, after the previous one, where the reference rests on this target
        resting = at_rest & (x_d == target) & (t > after)
        first = int(np.argmax(resting))
        last = first + int(np.argmin(resting[first:])) - 1 if not resting[first:].all() else len(t) - 1
        stop, end = t[first], t[last]
        dwell = (t >= stop) & (t <= end)
        assert max(0.0, float(np.max(np.sign(target - position) * (x[dwell] - target)))) <= 0.5e-3, target
        late = (t >= stop + 0.3) & (t <= end)
        assert end - stop >= 0.9 * move['dwell_s'] and np.ptp(x[late]) <= 20e-6, target
        position, after = target, end


def test_the_interpreted_fma_gives_the_compiled_ones_bits() -> None:
    """With the JIT off (``NUMBA_DISABLE_JIT=1``, as ``make bench`` times the interpreted loop) fma runs in
    Python: the same bits as the compiled intrinsic, special values included."""
    rng = np.random.default_rng(11)
    cases = [tuple(float(v) for v in rng.standard_normal(3) * 10.0 ** rng.integers(-8, 8, 3)) for _ in range(500)]
    cases += [(math.inf, 2.0, 1.0), (math.nan, 1.0, 0.0), (0.0, -1.0, 0.0), (1e308, 10.0, -math.inf),
              (1e308, 10.0, 0.0), (-1e308, 10.0, 1.0), (2.0, 3.0, math.nan)]
    for a, b, c in cases:
        compiled, interpreted = products.fma(a, b, c), products._fma_interpreted(a, b, c)
        assert compiled == interpreted or (math.isnan(compiled) and math.isnan(interpreted)), (a, b, c)
        assert math.copysign(1.0, compiled) == math.copysign(1.0, interpreted)

"""Motion references: point-to-point moves within their limits, the smooth sine, tables, software end positions."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pytest

from pneumatic_arc.experiment import motion, motion_profiles, scenario
from pneumatic_arc.experiment.scenario import ScenarioError

ROOT = Path(__file__).resolve().parents[1]
POINTS = (ROOT / 'config' / 'scenarios' / 'motion_points.yaml').read_text()
SINE = (ROOT / 'config' / 'scenarios' / 'motion_sine.yaml').read_text()


def write(tmp_path: Path, text: str, name: str = 's.yaml') -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def sampled(reference: motion.MotionReference, t: np.ndarray) -> np.ndarray:
    return np.array([reference.sample(float(v))[:4] for v in t])


@pytest.mark.parametrize(('distance', 'speed', 'accel', 'jerk'), [
    (0.2, 0.5, 5.0, 100.0),   # reaches speed and acceleration: the seven segments
    (0.01, 0.5, 5.0, 100.0),  # too short for the speed: a lower peak speed
    (0.3, 0.2, 50.0, 100.0),  # the jerk limits the acceleration first
    (-0.15, 0.5, 5.0, 1e5),   # backwards, nearly no jerk limit
])
def test_a_move_keeps_its_limits_and_ends_at_rest_on_its_target(distance: float, speed: float, accel: float,
                                                                jerk: float) -> None:
    move = motion_profiles.Move(0.1 + distance, speed, accel, 0.5)
    rows = motion_profiles.points_segments(1.0, 0.1, [move], jerk)
    ref = motion.segments_reference(rows, 1.0, (0.0, 0.5))
    stop = motion_profiles.move_times(1.0, 0.1, [move], jerk)[0][1]
    t = np.linspace(0.0, stop + 0.5, 20001)
    x = sampled(ref, t)
    assert np.max(np.abs(x[:, 1])) <= speed * (1 + 1e-9)
    assert np.max(np.abs(x[:, 2])) <= accel * (1 + 1e-9)
    assert np.max(np.abs(x[:, 3])) <= jerk * (1 + 1e-9)
    assert x[-1, 0] == move.target_m and x[-1, 1] == x[-1, 2] == 0.0
    # the position is the integral of the velocity, the velocity of the acceleration (an independent check of
    # the segments' polynomials against the trapezoidal rule)
    dt = t[1] - t[0]
    np.testing.assert_allclose(np.cumsum((x[1:, 1] + x[:-1, 1]) / 2) * dt + x[0, 0], x[1:, 0], atol=2e-7)
    # (an acceleration that jumps within a grid step, a jerk time below it, costs the rule up to a_max dt)
    np.testing.assert_allclose(np.cumsum((x[1:, 2] + x[:-1, 2]) / 2) * dt, x[1:, 1], atol=max(2e-5, 2 * accel * dt))
    # monotone toward the target: no point of a move lies past it (so a target within the limits keeps them)
    assert np.all(np.diff(x[:, 0]) * math.copysign(1.0, distance) >= -1e-12)


def test_the_reference_moves_start_stop_and_dwell_as_the_scenario_lists_them() -> None:
    sc = scenario.load(ROOT / 'config' / 'scenarios' / 'motion_points.yaml')
    ref = motion.make_motion(sc)
    moves = sc.motion_moves()
    assert [m.target_m for m in moves] == [0.25, 0.10, 0.40, 0.05]
    assert moves[0].start_s == 1.0 and [m.direction for m in moves] == [1.0, -1.0, 1.0, -1.0]
    for before, after in itertools.pairwise(moves):
        assert after.start_s == pytest.approx(before.stop_s + 1.0)  # the 1 s dwell
        assert before.end_s == after.start_s
    for m in moves:
        x_d, v_d, a_d, _, active = ref.sample(m.stop_s + 0.5)
        assert (x_d, v_d, a_d, active) == (m.target_m, 0.0, 0.0, True)
    assert ref.sample(0.5)[:3] == (0.05, 0.0, 0.0) and not ref.sample(0.5)[4]


def test_the_sine_starts_from_rest_and_is_the_sine_after_its_ramp() -> None:
    ref = motion.sine(0.15, 0.1, 0.5, 1.0, 1.0)
    x, v, a, j, _ = ref.sample(1.0)
    assert (x, v, a, j) == (0.15, 0.0, 0.0, 0.0)
    t = 1.0 + 1e-6
    assert abs(ref.sample(t)[1]) < 1e-9 and abs(ref.sample(t)[2]) < 1e-4  # no step in velocity or acceleration
    for t in (2.0, 3.7, 9.9):
        w = 2 * math.pi * 0.5
        expected = (0.15 + 0.1 * math.sin(w * (t - 1.0)), 0.1 * w * math.cos(w * (t - 1.0)))
        assert ref.sample(t)[:2] == pytest.approx(expected, abs=1e-15)
    # inside the ramp the derivatives are those of the position (central differences)
    h = 1e-6
    for t in (1.2, 1.5, 1.9):
        _, v0, a0, j0, _ = ref.sample(t)
        assert v0 == pytest.approx((ref.sample(t + h)[0] - ref.sample(t - h)[0]) / (2 * h), rel=1e-6)
        assert a0 == pytest.approx((ref.sample(t + h)[1] - ref.sample(t - h)[1]) / (2 * h), rel=1e-5)
        assert j0 == pytest.approx((ref.sample(t + h)[2] - ref.sample(t - h)[2]) / (2 * h), rel=1e-5)


def test_a_position_table_is_a_clamped_spline_through_its_rows(tmp_path: Path) -> None:
    (tmp_path / 'x.csv').write_text('time_s,position_m\n0.5,0.15\n1.5,0.25\n2.5,0.2\n3.0,0.2\n')
    text = SINE.split('motion:')[0] + 'motion:\n  type: position_csv\n  path: x.csv\nmetrics:\n  start_s: 0.5\n'
    sc = scenario.load(write(tmp_path, text))
    ref = motion.make_motion(sc)
    for t, x in ((0.5, 0.15), (1.5, 0.25), (2.5, 0.2), (3.0, 0.2), (5.0, 0.2), (0.1, 0.15)):
        assert ref.sample(t)[0] == pytest.approx(x, abs=1e-12)
    assert ref.sample(0.5)[1] == pytest.approx(0.0, abs=1e-12) and ref.sample(3.0)[1] == 0.0
    assert sc.motion_interval() == (0.5, 3.0)


@pytest.mark.parametrize(('edit', 'message'), [
    (('target_m: 0.40', 'target_m: 0.495'), r'reaches x_d = 0.49\d* m at .* past the software end positions '
                                           r'motion.min_position_m .. motion.max_position_m \(0.01 .. 0.49 m\)'),
    (('  max_position_m: 0.49', '  max_position_m: 0.0'), 'motion.min_position_m = 0.01 m must be below'),
    (('  min_position_m: 0.01', '  min_position_m: 0.06'), 'plant.initial_position_m = 0.05 m lies outside'),
    (('speed_m_per_s: 0.5, acceleration_m_per_s2: 5.0, dwell_s: 1.0}\n  min',
      'speed_m_per_s: 0.5, acceleration_m_per_s2: 5.0, dwell_s: 1.0, colour: red}\n  min'),
     r'motion.moves\[3\] must be a mapping of exactly target_m, speed_m_per_s, acceleration_m_per_s2, dwell_s'),
    (('{target_m: 0.10, speed_m_per_s: 0.5', '{target_m: 0.10, speed_m_per_s: 0.0'),
     r'motion.moves\[1\].speed_m_per_s = 0 is impossible'),
    (('  jerk_m_per_s3: 100.0', '  jerk_m_per_s3: -1.0'), 'motion.jerk_m_per_s3 = -1 is impossible'),
    (('duration: 8.0', 'duration: 6.0'), r'motion.moves end at 6.600 s, after the run'),
    (('  min_position_m: 0.01', '  min_position_m: 0.01\n  ramp_s: 1.0'), 'unknown key motion.ramp_s for type points'),
])
def test_a_points_motion_that_cannot_run_is_one_sentence(tmp_path: Path, edit: tuple[str, str], message: str) -> None:
    text = POINTS.replace(*edit)
    assert text != POINTS
    path = write(tmp_path, text)
    with pytest.raises(ScenarioError, match=message) as raised:
        scenario.load(path)
    assert str(raised.value).startswith(str(path)) and '\n' not in str(raised.value)


def test_a_sine_that_does_not_start_where_the_carriage_rests_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match=r'motion.offset_m = 0.2 m is not where the carriage starts'):
        scenario.load(write(tmp_path, SINE.replace('offset_m: 0.15', 'offset_m: 0.2')))
    with pytest.raises(ScenarioError, match='past the software end positions'):
        scenario.load(write(tmp_path, SINE.replace('amplitude_m: 0.1', 'amplitude_m: 0.145')))


def test_the_loader_checks_every_period_and_a_reference_within_its_limits_loads() -> None:
    sc = scenario.load(ROOT / 'config' / 'scenarios' / 'motion_sine.yaml')
    ref = motion.make_motion(sc)
    assert motion.check_limits(ref, sc.steps, sc.period_s) is None
    tight = motion.MotionReference(ref.kind, ref.constants, limits_m=(0.06, 0.24))
    first, x = motion.check_limits(tight, sc.steps, sc.period_s) or (0, 0.15)
    assert not 0.06 <= x <= 0.24 and ref.sample(first * sc.period_s)[0] == x
    assert all(0.06 <= tight.sample(k * sc.period_s)[0] <= 0.24 for k in range(first))

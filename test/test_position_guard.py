"""The position guard at the software end positions alone: which halves it holds, checked against the
plant's own force balance, its episodes, and where its end positions come from."""

from __future__ import annotations

import math

import pytest

from plant_sim.param_spec import ParameterError
from plant_sim.params import PlantParams
from plant_sim.plant import Plant
from pneumatic_arc.rig.bridge.position_guard import GUARD_RELEASE_M, PositionGuard, end_positions
from pneumatic_arc.rig.link.limits import VALVE_CLOSED_CENTRE_V

LOWER_M, UPPER_M = 0.05, 0.45
BIT = 256
CENTRE = VALVE_CLOSED_CENTRE_V


def drift_m_per_s(u_a: float, u_b: float) -> float:
    """The carriage's velocity after 30 ms of (u_a, u_b) from rest at mid-stroke, both chambers at 3 bar, no friction:
    the simulator's own answer to which way a command pair pushes."""
    plant = Plant(PlantParams(initial_position_m=0.25, initial_pressure_a_pa=3e5, friction_enabled=False,
                              pressure_noise_std_pa=0.0, position_noise_std_m=0.0), seed=1,
                  initial_pressure_b_pa=3e5)
    for _ in range(30):
        plant.step(u_a, u_b, 1e-3)
    return plant.truth().velocity_m_per_s


@pytest.mark.parametrize(('u_a', 'u_b'), [(8.0, CENTRE), (CENTRE, 2.0), (8.0, 2.0), (2.0, CENTRE), (CENTRE, 8.0),
                                          (2.0, 8.0), (8.0, 8.0), (2.0, 2.0)])
def test_no_pair_the_guard_passes_past_an_end_drives_the_carriage_further_out(u_a: float, u_b: float) -> None:
    for position, outward in ((UPPER_M + 1e-3, 1.0), (LOWER_M - 1e-3, -1.0)):
        guard = PositionGuard(LOWER_M, UPPER_M, bit=BIT)
        held_a, held_b, bits, _ = guard.apply(position, u_a, u_b)
        assert bits == BIT
        # each valve's half that pushes outward is held at the closed centre; the simulator agrees the rest
        # pushes back (or nothing, at the closed centre) and the half held would have pushed out
        for valve, given, held in (('a', u_a, held_a), ('b', u_b, held_b)):
            alone = (given, CENTRE) if valve == 'a' else (CENTRE, given)
            if held != given:
                assert held == CENTRE and outward * drift_m_per_s(*alone) > 1e-3
            elif given != CENTRE:
                assert outward * drift_m_per_s(*alone) < -1e-3
        if (held_a, held_b) != (CENTRE, CENTRE):
            assert outward * drift_m_per_s(held_a, held_b) < 0.0


def test_inside_the_end_positions_every_pair_passes_and_nothing_is_counted() -> None:
    guard = PositionGuard(LOWER_M, UPPER_M, bit=BIT)
    for x in (LOWER_M, 0.25, UPPER_M):
        assert guard.apply(x, 9.0, 1.0) == (9.0, 1.0, 0, 0)
        assert guard.apply(x, 1.0, 9.0) == (1.0, 9.0, 0, 0)
    assert guard.periods == guard.episodes == 0


def test_an_episode_lasts_until_the_carriage_is_back_inside_by_the_release_distance() -> None:
    guard = PositionGuard(LOWER_M, UPPER_M, bit=BIT)
    assert guard.apply(UPPER_M + 1e-6, 8.0, 5.0) == (5.0, 5.0, BIT, 1)
    # the sensor's noise around the end: held while past, but the same episode
    for x in (UPPER_M - 1e-6, UPPER_M + 2e-6, UPPER_M - GUARD_RELEASE_M / 2, UPPER_M + 1e-6):
        assert guard.apply(x, 8.0, 5.0)[3] == 0
    assert guard.episodes == 1 and guard.periods == 3
    guard.apply(UPPER_M - 1.1 * GUARD_RELEASE_M, 8.0, 5.0)  # back inside by the release distance: it ends
    assert guard.side == 0
    assert guard.apply(UPPER_M + 1e-6, 8.0, 5.0)[3] == 1 and guard.episodes == 2
    assert guard.apply(LOWER_M - 1e-6, 2.0, 5.0) == (5.0, 5.0, BIT, -1)  # the other end: an episode of its own
    assert guard.episodes == 3


def test_the_end_positions_are_the_scenarios_or_with_stroke_the_stroke_less_the_margin() -> None:
    both = {'type': 'sine', 'min_position_m': 0.01, 'max_position_m': 0.49}
    assert end_positions('scenario', 0.005, both, stroke_m=0.5, initial_position_m=0.15) == (0.01, 0.49)
    assert end_positions('stroke', 0.005, both, stroke_m=0.5, initial_position_m=0.15) == (0.01, 0.49)
    # an open loop that sets none (it rests on chamber A's end stop) is not guarded unless asked
    none: dict[str, object] = {'type': 'back_and_forth'}
    assert end_positions('scenario', 0.005, none, stroke_m=0.5, initial_position_m=0.0) == (-math.inf, math.inf)
    assert end_positions('stroke', 0.005, {'type': 'sine', 'max_position_m': 0.3}, stroke_m=0.5,
                         initial_position_m=0.1) == (0.005, 0.3)
    assert end_positions('off', 0.005, both, stroke_m=0.5, initial_position_m=0.15) == (-math.inf, math.inf)
    assert not PositionGuard(-math.inf, math.inf, bit=BIT).armed
    with pytest.raises(ParameterError, match=r'position_guard stroke .* starts at 0 m: start it inside them'):
        end_positions('stroke', 0.005, none, stroke_m=0.5, initial_position_m=0.0)

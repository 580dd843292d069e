"""The bridge's guards in a session, without ROS: chamber A's over-pressure interlock beside chamber B's, and
the position guard at the scenario's software end positions, checked on what reaches the rig (a recording
backend) and, for the carriage, on the simulated rig itself."""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from graph_support import needs_install
from test_bridge_session import Out, answer, bridge_for, short_text

from pneumatic_arc.experiment import scenario
from pneumatic_arc.rig.bridge.backend import Reading
from pneumatic_arc.rig.bridge.params import BridgeParams
from pneumatic_arc.rig.bridge.session import Bridge
from pneumatic_arc.rig.link import protocol as p
from pneumatic_arc.rig.link.limits import VALVE_CLOSED_CENTRE_V as CENTRE

ROOT = Path(__file__).resolve().parents[1]
UPPER_M = 0.08
"""The short scenario's upper software end position in these tests (it travels 0.1 m from 0)."""


def short_scenario(tmp_path: Path, motion_extra: str = '') -> scenario.Scenario:
    """The bridge tests' short scenario, travelling 0.05 m, with ``motion_extra`` lines in its motion section."""
    path = tmp_path / 'short.yaml'
    path.write_text(short_text().replace('travel_m: 0.1', 'travel_m: 0.05' + motion_extra))
    return scenario.load(path)


def test_above_its_limit_chamber_a_vents_and_says_so_by_name_while_chamber_b_keeps_its_keys(tmp_path: Path) -> None:
    limit = BridgeParams().max_pressure_a_pa
    sc = short_scenario(tmp_path)
    bridge, out, backend = bridge_for(sc)
    backend.give(0, pressure_a_pa=limit - 1.0)  # within the margin: valve A may not charge, may vent
    bridge.pump()
    answer(bridge, 0, 8.0, 6.0)
    assert backend.written[-1] == (0, CENTRE, 6.0, False)
    backend.give(1, pressure_a_pa=limit + 1e4)
    bridge.pump()
    assert out.samples[-1][1] & p.STATUS_INTERLOCK_A and not out.samples[-1][1] & p.STATUS_INTERLOCK
    answer(bridge, 1, 8.0, 6.0)
    assert backend.written[-1] == (1, 0.0, 6.0, False)  # chamber A to exhaust, chamber B as commanded
    assert bridge.diagnose_now
    # sample 1's session time (its bag time), not the wall clock the log stamps every line with
    assert ('error', f'at {sc.period_s:.3f} s (session time) chamber A at {limit + 1e4:.0f} Pa, above '
                     'max_pressure_a_pa: venting') in out.lines
    backend.give(2, pressure_a_pa=limit + 1e4)
    bridge.pump()
    assert out.samples[-1][1] & p.STATUS_VENTING_A and not out.samples[-1][1] & p.STATUS_VENTING
    level, message, values = bridge.health()
    assert level == 2 and message.startswith('chamber A over-pressure: venting')
    stats = bridge.stats()
    assert (stats['vent_episodes_a'], stats['overpressure_periods_a']) == (1, 2)
    # chamber B's names of today stay chamber B's
    assert (stats['vent_episodes'], stats['overpressure_periods'], stats['vent_episodes_b']) == (0, 0, 0)
    assert values['overpressure_periods_a'] == '2' and values['overpressure_periods'] == '0'


def test_a_limit_for_chamber_a_is_checked_as_chamber_bs() -> None:
    from plant_sim.param_spec import ParameterError
    with pytest.raises(ParameterError, match='overpressure_margin_pa = 200000 Pa must be below max_pressure_a_pa'):
        BridgeParams(max_pressure_a_pa=2e5, overpressure_margin_pa=2e5)
    with pytest.raises(ParameterError, match=r'plant_node: max_pressure_a_pa = 1.2e\+06 Pa is at or above what the'):
        BridgeParams(max_pressure_a_pa=1.2e6).check_against(period_s=1e-3, control_rate_hz=1e3, ambient_pa=1e5,
                                                            sensor_range_pa=1e6)


def test_past_the_upper_end_position_the_outward_halves_are_held_and_the_way_back_passes(tmp_path: Path) -> None:
    sc = short_scenario(tmp_path, f'\n  min_position_m: 0.0\n  max_position_m: {UPPER_M}')
    bridge, out, backend = bridge_for(sc)
    backend.give(0, position_m=UPPER_M - 1e-3)
    bridge.pump()
    answer(bridge, 0, 8.0, 2.0)  # inside: passes
    assert backend.written[-1] == (0, 8.0, 2.0, False)
    backend.give(1, position_m=UPPER_M + 1e-4)
    bridge.pump()
    answer(bridge, 1, 8.0, 2.0)  # charging A and venting B both push toward chamber B: held
    assert backend.written[-1] == (1, CENTRE, CENTRE, False)
    backend.give(2, position_m=UPPER_M + 2e-4)
    bridge.pump()
    assert out.samples[-1][1] & p.STATUS_END_POSITION
    answer(bridge, 2, 2.0, 8.0)  # venting A and charging B bring it back: they pass
    assert backend.written[-1] == (2, 2.0, 8.0, False)
    backend.give(3, position_m=UPPER_M + 1e-4)
    bridge.pump()
    answer(bridge, 3, 6.0, 8.0)  # one half out, one back: the outward one is held
    assert backend.written[-1] == (3, CENTRE, 8.0, False)
    warnings = [text for level, text in out.lines if level == 'warning']
    assert len(warnings) == 1 and f'past the upper end position {UPPER_M:g} m' in warnings[0]  # one episode, one line
    # it names the session time of the sample it judged (sample 1), as the bag's time_s has it
    assert warnings[0].startswith(f'at {sc.period_s:.3f} s (session time) the carriage at '), warnings[0]
    assert bridge.health()[0] == 1
    stats = bridge.stats()
    assert (stats['end_position_episodes'], stats['end_position_periods']) == (1, 3)


def test_in_real_time_the_guards_act_on_the_pair_and_the_safe_state_passes_the_position_guard(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    sc = short_scenario(tmp_path, f'\n  min_position_m: 0.0\n  max_position_m: {UPPER_M}')
    bridge, _, backend = bridge_for(sc, mode='realtime')
    now = [100.0]
    monkeypatch.setattr('time.monotonic', lambda: now[0])
    limit = BridgeParams().max_pressure_a_pa
    backend.give(0, position_m=UPPER_M + 1e-3, pressure_a_pa=limit + 1e4)
    bridge.pump()
    answer(bridge, 0, 8.0, 2.0)  # past the upper end and chamber A over its limit: A vents, B held at the centre
    assert backend.written[-1] == (0, 0.0, CENTRE, False)
    now[0] += BridgeParams().command_timeout_s + 0.001  # stale: the safe state, which drives nothing
    backend.give(1, position_m=UPPER_M + 1e-3)
    bridge.pump()
    assert backend.written[-1] == (1, CENTRE, CENTRE, True)
    assert bridge.stats()['end_position_periods'] == 1


def test_a_scenario_that_sets_no_end_positions_leaves_an_open_loop_on_its_end_stop_alone(tmp_path: Path) -> None:
    """The reference scenarios' open loop rests on chamber A's end stop (measured a few um below 0), chamber B
    charging: with the default position_guard the bridge passes that as it is."""
    bridge, out, backend = bridge_for(short_scenario(tmp_path))
    backend.give(0, position_m=-4e-5)
    bridge.pump()
    answer(bridge, 0, 1.0, 8.0)
    assert backend.written[-1] == (0, 1.0, 8.0, False)
    assert bridge.stats()['end_position_periods'] == 0 and not [1 for level, _ in out.lines if level == 'warning']


class Readings(Out):
    """The node's side, keeping every sample's reading too."""

    def __init__(self) -> None:
        super().__init__()
        self.readings: list[Reading] = []

    def sample(self, reading: Reading, status: int, stamp_ns: int) -> None:
        super().sample(reading, status, stamp_ns)
        self.readings.append(reading)


def drive_simulated_rig(sc: scenario.Scenario, guard: str, out_until_s: float) -> tuple[Readings, Bridge]:
    """A lockstep session on the simulated rig (the ``sim`` backend) whose valve A charges chamber A at 7 V until
    ``out_until_s`` and then vents it (2 V) while valve B charges chamber B (8 V): out toward chamber B, then back."""
    out = Readings()
    bridge = Bridge(BridgeParams(position_guard=guard), sc, out)
    bridge.configure(lambda: None)
    bridge.activate()
    bridge.on_deadline()
    answered = -1
    while not bridge.finished:
        k = out.readings[-1].index
        assert k > answered
        answered = k
        u_a, u_b = (7.0, CENTRE) if k * sc.period_s < out_until_s else (2.0, 8.0)
        bridge.command('a', k * bridge.period_ns, u_a, time.time_ns())
        bridge.command('b', k * bridge.period_ns, u_b, time.time_ns())
    return out, bridge


def test_on_the_simulated_rig_the_guard_stops_the_push_out_and_the_controller_brings_the_carriage_back(
        tmp_path: Path) -> None:
    text = (ROOT / 'config' / 'scenarios' / 'motion_sine.yaml').read_text()
    path = tmp_path / 'guarded.yaml'
    path.write_text(text.replace('duration: 10.0', 'duration: 1.5').replace('max_position_m: 0.49',
                                                                          'max_position_m: 0.2'))
    sc = scenario.load(path)
    guarded, bridge = drive_simulated_rig(sc, 'scenario', 0.8)
    free, _ = drive_simulated_rig(sc, 'off', 0.8)

    def true_x(out: Readings) -> list[float]:
        return [r.truth.position_m for r in out.readings]
    x_guarded, x_free = true_x(guarded), true_x(free)
    past = [i for i, r in enumerate(guarded.readings) if r.position_m > 0.2]
    print(f'pushed out at 7 V: the carriage reaches {max(x_free):.3f} m unguarded, {max(x_guarded):.3f} m with the '
          f'guard at 0.2 m ({len(past)} periods past it); back to {x_guarded[-1]:.3f} m')
    assert past and max(x_free) > 0.2 + 0.08  # unguarded, valve A drives it on against chamber B's trapped gas
    # guarded, the push stops at the end position: what carries it further is the gas already in the chambers
    assert max(x_guarded) < 0.2 + 0.5 * (max(x_free) - 0.2)
    assert all(guarded.samples[i + 1][1] & p.STATUS_END_POSITION for i in past if i + 1 < len(guarded.samples))
    # and the way back passes: the carriage comes back inside the end positions
    assert x_guarded[-1] < 0.2 - 0.02 and bridge.stats()['end_position_episodes'] >= 1




GUARDED_MOVE = """motion:
  type: points
  start_s: 0.5
  jerk_m_per_s3: 100.0
  moves:
    - {target_m: 0.25, speed_m_per_s: 0.5, acceleration_m_per_s2: 5.0, dwell_s: 1.0}
  min_position_m: 0.01
  max_position_m: 0.250001
"""
"""One move of motion_points, to an upper end position 1 um past its target: PID overshoots it by about a mm."""


@needs_install
@pytest.mark.slow
def test_a_session_whose_carriage_overshoots_an_end_and_charges_chamber_a_past_its_limit_is_guarded(
        tmp_path: Path) -> None:
    """Lockstep, motion_pid from 0.05 to 0.25 m with chamber A's limit at 420 kPa (it charges to 497 kPa at the
    move's start, unguarded): the session equals the unguarded in-process run up to the first guarded period, and
    from there the guards' bits, counts and applied voltages say what they did."""
    import numpy as np

    from pneumatic_arc.bag import reader as bag_reader
    from pneumatic_arc.experiment import runner, session

    text = (ROOT / 'config' / 'scenarios' / 'motion_points.yaml').read_text()
    path = tmp_path / 'guarded.yaml'
    path.write_text(text[:text.index('motion:')].replace('duration: 8.0', 'duration: 2.5') + GUARDED_MOVE
                    + text[text.index('metrics:'):])
    sc = scenario.load(path)
    limit = 4.2e5
    result = session.run_session(sc, 'arc', tmp_path / 'bag', motion='motion_pid', compose=True, quiet=True,
                                 plant_overrides={'max_pressure_a_pa': f'{limit}'})
    assert result.exit_status == 0
    data = bag_reader.read(result.bag).data
    free = runner.run(sc, 'arc', motion='motion_pid').data  # the loop without the bridge's guards
    status = data['rig_status'].astype(int)
    guarded = p.STATUS_END_POSITION | p.STATUS_INTERLOCK_A | p.STATUS_VENTING_A | p.STATUS_INTERLOCK | p.STATUS_VENTING
    first = int(np.argmax(status & guarded > 0))  # sample k carries what the guards did to the answer of k - 1
    assert first > 0
    for key in ('x_measured_m', 'p_a_measured_pa', 'p_b_measured_pa', 'u_a_v', 'u_b_v'):
        np.testing.assert_array_equal(data[key][:first], free[key][:first], err_msg=key)
    assert data['p_a_true_pa'][first] != free['p_a_true_pa'][first]
    # chamber A: vented at 0 V whenever the bit says so, its peak below the unguarded one
    venting = status & p.STATUS_VENTING_A > 0
    held_a = status & p.STATUS_INTERLOCK_A > 0
    assert venting.any() and np.all(data['u_a_applied_v'][venting] == 0.0)
    assert np.all(data['u_a_applied_v'][held_a] == 5.0)
    assert result.stats['overpressure_periods_a'] == int(np.sum(venting | held_a))
    assert result.stats['overpressure_periods'] == 0  # chamber B's names stay chamber B's
    peak, free_peak = float(np.nanmax(data['p_a_true_pa'])), float(np.max(free['p_a_true_pa']))
    # the carriage: past the end, no valve pushes it further out (valve A at most, valve B at least the centre)
    past = status & p.STATUS_END_POSITION > 0
    assert past.any() and np.all(data['u_a_applied_v'][past] <= 5.0) and np.all(data['u_b_applied_v'][past] >= 5.0)
    assert abs(result.stats['end_position_periods'] - int(np.sum(past))) <= 1  # the last answer shows in no sample
    print(f'guarded session: chamber A {int(venting.sum())} periods venting, {int(held_a.sum())} held, true peak '
          f'{peak / 1e3:.1f} kPa (limit {limit / 1e3:.0f}, unguarded {free_peak / 1e3:.1f}); {int(past.sum())} periods '
          f'past the end, true x max {np.nanmax(data["x_true_m"]) * 1e3:.2f} mm (unguarded '
          f'{np.max(free["x_true_m"]) * 1e3:.2f}), final error {abs(data["x_measured_m"][-1] - 0.25) * 1e6:.0f} um')
    assert peak < free_peak
    # and the controller brings the carriage back: it ends at its target
    assert abs(float(data['x_measured_m'][-1]) - 0.25) < 1e-3

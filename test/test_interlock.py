"""The over-pressure interlock alone: its thresholds and its hysteresis, from its definition."""

from pneumatic_arc.rig.bridge.interlock import VENT_RELEASE_PA, Interlock

MAX_PA, MARGIN_PA = 8.0e5, 20e3
HOLD, VENT = 1, 2


def test_below_the_margin_every_command_passes() -> None:
    lock = Interlock(MAX_PA, MARGIN_PA, interlock_bit=HOLD, venting_bit=VENT)
    for command in (0.0, 5.0, 9.5):
        assert lock.apply(MAX_PA - MARGIN_PA - 1.0, command) == (command, 0, False)
    assert lock.periods == lock.episodes == 0


def test_within_the_margin_charging_is_held_at_the_closed_centre_and_exhausting_passes() -> None:
    lock = Interlock(MAX_PA, MARGIN_PA, interlock_bit=HOLD, venting_bit=VENT)
    assert lock.apply(MAX_PA - 1.0, 8.0) == (5.0, HOLD, False)
    assert lock.apply(MAX_PA - 1.0, 3.0) == (3.0, 0, False)
    assert lock.periods == 1 and lock.episodes == 0


def test_above_the_limit_it_vents_until_the_release_pressure_and_counts_one_episode() -> None:
    lock = Interlock(MAX_PA, MARGIN_PA, interlock_bit=HOLD, venting_bit=VENT)
    assert lock.apply(MAX_PA + 1.0, 8.0) == (0.0, VENT, True)
    # back below the limit but above the release pressure: still venting, the same episode
    assert lock.apply(MAX_PA - VENT_RELEASE_PA + 1.0, 8.0) == (0.0, VENT, False)
    # below the release pressure: venting ends; within the margin a charging command is held
    release = MAX_PA - VENT_RELEASE_PA - 1.0
    assert lock.apply(release, 8.0) == ((5.0, HOLD, False) if release > MAX_PA - MARGIN_PA else (8.0, 0, False))
    assert lock.apply(MAX_PA + 1.0, 8.0) == (0.0, VENT, True)
    assert lock.episodes == 2 and lock.periods >= 3


def test_each_chamber_has_its_own_instance_named_for_its_chamber() -> None:
    a = Interlock(MAX_PA, MARGIN_PA, interlock_bit=HOLD, venting_bit=VENT, chamber='A')
    b = Interlock(MAX_PA, MARGIN_PA, interlock_bit=HOLD, venting_bit=VENT)
    assert a.apply(MAX_PA + 1.0, 8.0) == (0.0, VENT, True)
    assert b.apply(MAX_PA - MARGIN_PA - 1.0, 8.0) == (8.0, 0, False)  # chamber B's state is its own
    assert (a.chamber, b.chamber) == ('A', 'B') and (a.episodes, b.episodes) == (1, 0)

"""CommandPairs and PeriodCounts against hand-made sequences of commands and samples."""

from __future__ import annotations

import pytest

from pneumatic_arc.rig.bridge.command_pairs import KEEP_PUBLISHED, CommandPairs
from pneumatic_arc.rig.bridge.period_counts import PeriodCounts


def test_a_pair_goes_out_once_both_halves_are_in_whichever_comes_first() -> None:
    pairs = CommandPairs()
    assert pairs.put('a', 3, 1.5, 0) is None
    assert pairs.put('b', 3, 6.25, 0) == (1.5, 6.25)
    pairs.answer(3)
    assert pairs.put('b', 4, 7.0, 0) is None
    assert pairs.put('a', 4, 2.0, 0) == (2.0, 7.0)  # (u_a, u_b), not in order of arrival
    pairs.answer(4)
    assert pairs.answered == 4


def test_a_sample_answered_already_takes_nothing_more() -> None:
    pairs = CommandPairs()
    assert pairs.put('a', 5, 1.0, 0) is None
    assert pairs.put('b', 5, 2.0, 0) == (1.0, 2.0)
    pairs.answer(5)
    # a re-sent lockstep step's answer, and a late duplicate of an older sample's: dropped, not filed
    assert pairs.put('a', 5, 9.0, 0) is None and pairs.put('b', 5, 9.0, 0) is None
    assert pairs.put('b', 2, 9.0, 0) is None
    assert pairs.pending == {'a': {}, 'b': {}}
    pairs.answer(7)  # the safe state answered samples 6 and 7
    assert pairs.put('a', 6, 1.0, 0) is None and pairs.pending['a'] == {}


def test_a_newer_pair_drops_every_older_half_so_the_rig_never_gets_an_old_one() -> None:
    pairs = CommandPairs()
    assert pairs.put('a', 10, 1.0, 0) is None  # valve B's command for sample 10 was lost
    assert pairs.put('b', 9, 3.0, 0) is None  # and valve A's for sample 9
    assert pairs.put('a', 11, 2.0, 0) is None
    assert pairs.put('b', 11, 4.0, 0) == (2.0, 4.0)
    assert pairs.pending == {'a': {}, 'b': {}}
    # sample 10's other half, coming now, finds nothing to pair with
    assert pairs.put('b', 10, 5.0, 0) is None


def test_latency_is_the_samples_publication_to_valve_b_received() -> None:
    pairs = CommandPairs()
    for k in range(50):
        published = 1_000_000_000 + k * 1_000_000
        pairs.published(k, published)
        pairs.put('a', k, 0.0, published + 900_000)  # valve A's time does not count
        pairs.put('b', k, 0.0, published + 350_000)
    assert pairs.latencies.total == 50
    assert pairs.latencies.percentile_ms(50.0) == pytest.approx(0.35, abs=0.011)  # 10 µs bins, upper edges
    pairs.put('b', 60, 0.0, 0)  # never published: no figure
    assert pairs.latencies.total == 50


def test_publication_times_are_kept_only_for_recent_samples() -> None:
    pairs = CommandPairs()
    for k in range(10 * KEEP_PUBLISHED):
        pairs.published(k, k)
    assert len(pairs._published_ns) <= 2 * KEEP_PUBLISHED + 1
    assert max(pairs._published_ns) == 10 * KEEP_PUBLISHED - 1


def test_period_counts_sum_missed_periods_by_second() -> None:
    counts = PeriodCounts(period_ns=1_000_000)
    counts.missed(10, 1)
    counts.missed(999, 2)  # a sample that came two periods late: both periods had no fresh command
    counts.missed(1000, 1)
    counts.missed(2500, 4)
    counts.sample(3)
    counts.sample(0)
    counts.sample(-1)  # a re-sent sample (index not newer): no overrun
    d = counts.as_dict()
    assert d['missing_commands'] == 8 == sum(d['missing_by_second'].values())
    assert d['missing_by_second'] == {'0': 3, '1': 1, '2': 4}
    assert d['overruns'] == 3

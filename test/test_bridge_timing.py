"""BridgeTiming against hand-made times: each stage is the difference of its two instants."""

from __future__ import annotations

import pytest

from pneumatic_arc.rig.bridge.timing import STAGES, BridgeTiming


def test_each_stage_is_the_time_between_its_two_instants() -> None:
    timing = BridgeTiming()
    assert timing.as_dict() is None
    for k in range(100):
        t = 10.0 + k * 1e-3
        timing.received(k, t, t - 0.08e-3)  # at the host 80 µs before the thread had it
        timing.published(t + 0.15e-3)
        timing.commanded(k, t + 0.65e-3)
        timing.sent(k, t + 0.70e-3)
    stages = timing.as_dict()
    assert stages is not None and list(stages) == list(STAGES)
    # histogram bins of 10 µs, upper edges
    for name, ms in zip(STAGES, (0.08, 0.15, 0.50, 0.05), strict=True):
        assert stages[name]['p50_ms'] == pytest.approx(ms, abs=0.011)
        assert stages[name]['p99_ms'] == pytest.approx(ms, abs=0.011)


def test_a_stage_counts_only_the_newest_sample_once() -> None:
    timing = BridgeTiming()
    timing.received(1, 1.0)
    timing.published(1.0001)
    timing.published(1.5)  # a second publication of the same sample (a re-send): not a new figure
    timing.commanded(0, 1.0004)  # commands answering an older sample: not this sample's
    timing.received(2, 1.001)  # a newer sample before sample 1 was answered replaces it
    timing.commanded(1, 1.0012)  # sample 1's commands, now late: not counted
    timing.published(1.0013)
    timing.commanded(2, 1.0016)
    timing.sent(2, 1.0017)
    timing.sent(2, 1.9)  # a second datagram for the same answer: not counted
    counts = {name: h.total for name, h in timing.stages.items()}
    assert counts == {'arrival_to_receipt': 0, 'receipt_to_publication': 2, 'publication_to_commands': 1,
                      'commands_to_sent': 1}
    stages = timing.as_dict()
    assert stages is not None
    assert 'arrival_to_receipt' not in stages  # no arrival time given (a link without kernel timestamps)
    assert stages['publication_to_commands']['p50_ms'] == pytest.approx(0.3, abs=0.011)

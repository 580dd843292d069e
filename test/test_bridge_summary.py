"""The bridge's line at the end of a session: short and readable; the statistics stay whole elsewhere."""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Any

import pytest

from pneumatic_arc.experiment import domains
from pneumatic_arc.rig.bridge.summary import finished_line

ROOT = Path(__file__).resolve().parents[1]


def test_the_finished_line_rounds_what_it_shows_and_leaves_the_rest_to_the_statistics() -> None:
    stats = {'mode': 'realtime', 'backend': 'udp', 'steps': 10000, 'wall_time_s': 10.450000000000003,
             'real_time_factor': 0.9569377990430622, 'missing_commands': 41, 'missing_by_second': {'0': 3, '1': 38},
             'safe_state_periods': 0, 'overruns': 2, 'resends': 1, 'overpressure_periods': 0, 'vent_episodes': 0,
             'latency_p50_ms': 0.45000000000000007, 'latency_p99_ms': 1.2300000000000002,
             'rig': {'identity': 'pneumatic_arc rig-target 0.5.0', 'max_pressure_pa': 900000.0}, 'failure': None,
             'clock_messages': 0, 'link': {'bad_datagrams': 0}, 'bridge_timing': {'p50_ms': 0.1}}
    line = finished_line(stats)
    assert line == ('finished: 10000 steps, realtime on udp, 10.45 s (0.96x real time); latency p50 0.45 ms, '
                    'p99 1.23 ms; 41 periods without a fresh command, 2 overruns, 0 safe-state periods, '
                    'over-pressure periods A 0 / B 0, 0 periods past an end position, 1 re-sends')
    assert 'failure: the rig link is lost' in finished_line({**stats, 'failure': 'the rig link is lost'})


@pytest.fixture
def plant(monkeypatch: pytest.MonkeyPatch) -> Any:
    """A PlantNode in this process, built and not started (no rig opened)."""
    import rclpy

    from pneumatic_arc.nodes.plant_node import PlantNode

    monkeypatch.setitem(os.environ, 'ROS_DOMAIN_ID', str(domains.scratch()))
    monkeypatch.setitem(os.environ, 'ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    sine = ROOT / 'config' / 'scenarios' / 'sine_moving.yaml'
    rclpy.init(args=['--ros-args', '-p', f'scenario_file:={sine}'])
    try:
        node = PlantNode()
        yield node
        node.destroy_node()
    finally:
        rclpy.shutdown()


def test_the_bridge_logs_one_short_line_when_it_finishes(plant: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    said: list[str] = []

    class Logger:
        def info(self, text: str) -> None:
            said.append(text)

    monkeypatch.setattr(plant, 'get_logger', Logger)
    plant.bridge.k = 9999
    plant.bridge.pairs.latencies.add(0.45e-3)
    plant.bridge.finish()
    [line] = said
    assert line.startswith('finished: 10000 steps, lockstep on sim') and len(line) < 300, line
    assert '{' not in line and not re.search(r'\d\.\d{6,}', line), line  # no dict repr, no float noise
    info = plant.outbox[-1][1].data  # rig/info still carries the whole statistics
    assert '"statistics"' in info and '"missing_by_second"' in info

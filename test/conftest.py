"""Shared fixtures: the repository root and the reference scenarios."""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import pytest
from graph_support import SHORT
from rig_targets import C_TARGET, KINDS, RigTarget

from pneumatic_arc.experiment import domains, scenario

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / 'config' / 'scenarios'


@pytest.fixture(autouse=True)
def _scratch_domains_released() -> Iterator[None]:
    """The scratch domains a test leased (domains.scratch) are free again once it ends."""
    yield
    domains.release_scratch()


@pytest.fixture
def step_scenario() -> scenario.Scenario:
    return scenario.load(SCENARIOS / 'step_moving.yaml')


@pytest.fixture
def sine_scenario() -> scenario.Scenario:
    return scenario.load(SCENARIOS / 'sine_moving.yaml')


@pytest.fixture
def short_scenario(tmp_path: Path) -> scenario.Scenario:
    """A 1.2 s step with motion (graph_support.SHORT), as a file the nodes can read."""
    path = tmp_path / 'short.yaml'
    path.write_text(SHORT)
    return scenario.load(path)


@pytest.fixture
def ros_domain(monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    """rclpy initialised on a domain of its own, localhost only, shut down afterwards."""
    import rclpy

    monkeypatch.setitem(os.environ, 'ROS_DOMAIN_ID', str(domains.scratch()))
    monkeypatch.setitem(os.environ, 'ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    rclpy.init()
    try:
        yield
    finally:
        rclpy.shutdown()


@pytest.fixture(params=KINDS)
def rig_target(request: pytest.FixtureRequest) -> RigTarget:
    """The rig target an end-to-end rig test runs against (test/rig_targets.py): the Python reference target,
    and the C target of firmware/ where ``make firmware`` has built it."""
    if request.param == 'c' and not C_TARGET.exists():
        pytest.skip(f'no C target: {C_TARGET.relative_to(ROOT)} is not built (make firmware)')
    return RigTarget(str(request.param))

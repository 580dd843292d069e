"""Shared fixtures: the repository root and the reference scenarios."""

from __future__ import annotations

from pathlib import Path

import pytest

from pneumatic_arc.experiment import scenario

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / 'config' / 'scenarios'


@pytest.fixture
def step_scenario() -> scenario.Scenario:
    return scenario.load(SCENARIOS / 'step_moving.yaml')


@pytest.fixture
def sine_scenario() -> scenario.Scenario:
    return scenario.load(SCENARIOS / 'sine_moving.yaml')

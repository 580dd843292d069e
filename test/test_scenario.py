"""Strict scenario loading: every user mistake names the key and the file."""

from __future__ import annotations

import contextlib
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pneumatic_arc.experiment import scenario
from pneumatic_arc.experiment.scenario import ScenarioError

ROOT = Path(__file__).resolve().parents[1]
STEP = (ROOT / 'config' / 'scenarios' / 'step_moving.yaml').read_text()


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / 's.yaml'
    path.write_text(text)
    return path


def test_reference_scenarios_are_the_shared_ones_unchanged() -> None:
    shared = ROOT.parent / 'shared' / 'scenarios'
    if not shared.is_dir():
        pytest.skip('no ../shared/scenarios beside this checkout')
    for name in ('step_moving.yaml', 'sine_moving.yaml'):
        assert (ROOT / 'config' / 'scenarios' / name).read_text() == (shared / name).read_text()


def test_reference_scenario_loads_with_yaml_1_2_numbers(step_scenario: scenario.Scenario) -> None:
    assert step_scenario.plant.dead_volume_m3 == 1.5e-5  # written 1.5e-5, a string under YAML 1.1
    assert step_scenario.steps == 10000 and step_scenario.is_step()
    assert step_scenario.motion_interval() == (4.0, 7.0)


@pytest.mark.parametrize(('edit', 'message'), [
    (('seed: 1', 'seed: 1\ncolour: red'), "unknown key 'colour'"),
    (('  valve_area_scale: 1.0', '  valve_area_scal: 1.0'), 'valve_area_scal'),
    (('  bandwidth_hz: 2.0\n', ''), 'reference.bandwidth_hz is missing'),
    (('duration: 10.0', 'duration: -1'), 'duration'),
    (('  bore_m: 0.025', '  bore_m: -0.025'), 'bore_m'),
    (('  final_pa: 350000.0', '  final_pa: -5.0'), 'final_pa'),
    (('  final_pa: 350000.0', '  final_pa: 900000.0'), 'final_pa'),
    (('  travel_m: 0.2', '  travel_m: 0.9'), 'travel_m'),
    (('  type: back_and_forth', '  type: teleport'), 'motion.type'),
    (('  moving_mass_kg: 1.5', '  moving_mass_kg: heavy'), 'moving_mass_kg'),
    (('  start_s: 0.5', '  start_s: .nan'), 'start_s'),
    (('seed: 1', 'seed: 1\nseed: 2'), 'not valid YAML'),
])
def test_mistakes_name_the_key_and_the_file(tmp_path: Path, edit: tuple[str, str], message: str) -> None:
    old, new = edit
    assert old in STEP
    path = write(tmp_path, STEP.replace(old, new, 1))
    with pytest.raises(ScenarioError, match=message) as info:
        scenario.load(path)
    assert str(path) in str(info.value)


def test_csv_reference_is_read_relative_to_the_scenario(tmp_path: Path) -> None:
    (tmp_path / 'ref.csv').write_text('time_s,pressure_pa\n0,250000\n5,350000\n10,300000\n')
    text = STEP.split('reference:')[0] + 'reference:\n  type: csv\n  path: ref.csv\nmotion:\n  type: none\n'
    sc = scenario.load(write(tmp_path, text))
    ref = sc.reference()
    assert ref.sample(2.5) == pytest.approx((300000.0, 20000.0))


def test_bad_csv_names_the_problem(tmp_path: Path) -> None:
    (tmp_path / 'ref.csv').write_text('time_s,pressure_pa\n0,250000\n0,350000\n')
    text = STEP.split('reference:')[0] + 'reference:\n  type: csv\n  path: ref.csv\nmotion:\n  type: none\n'
    with pytest.raises(ScenarioError, match='increase strictly'):
        scenario.load(write(tmp_path, text)).reference()


@settings(max_examples=60, deadline=None)
@given(st.text(max_size=300))
def test_arbitrary_text_is_a_scenario_error_or_a_scenario(tmp_path_factory: pytest.TempPathFactory,
                                                          text: str) -> None:
    path = tmp_path_factory.mktemp('h') / 's.yaml'
    path.write_text(text)
    with contextlib.suppress(ScenarioError):
        scenario.load(path)

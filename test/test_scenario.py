"""Strict scenario loading: every user mistake names the key and the file."""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import io
import math
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from ruamel.yaml import YAML

from plant_sim import param_spec
from plant_sim.params import PlantParams
from pneumatic_arc.bounds import MAX_YAML_BYTES, MAX_YAML_DEPTH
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


def test_a_duration_shorter_than_one_period_is_refused_by_the_loader(tmp_path: Path) -> None:
    text = STEP.replace('duration: 10.0', 'duration: 1e-9').replace('time_s: 1.0', 'time_s: 0.0').replace(
        '  start_s: 0.5', '  start_s: 0.0').split('motion:')[0] + 'motion:\n  type: none\n'
    path = write(tmp_path, text)
    with pytest.raises(ScenarioError, match=r'duration = 1e-09 s is shorter than one control period \(0.001 s'):
        scenario.load(path)
    one = scenario.load(write(tmp_path, STEP.replace('duration: 10.0', 'duration: 0.001').replace(
        'time_s: 1.0', 'time_s: 0.0').replace('start_s: 4.0', 'start_s: 0.0').replace('end_s: 7.0', 'end_s: 0.001')
        .replace('  start_s: 0.5', '  start_s: 0.0')))
    assert one.steps == 1  # one whole period is a run


def test_a_metrics_window_past_the_last_period_is_refused(tmp_path: Path) -> None:
    path = write(tmp_path, STEP.replace('  start_s: 0.5', '  start_s: 10.0'))
    with pytest.raises(ScenarioError, match=r'metrics.start_s = 10 is impossible: it must be <= 9.999'):
        scenario.load(path)


def test_an_integer_past_any_float_is_a_scenario_error(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match='duration must be a finite number, not 1000'):
        scenario.load(write(tmp_path, STEP.replace('duration: 10.0', 'duration: 1' + '0' * 400)))
    with pytest.raises(ScenarioError, match='plant: bore_m must be finite, not 1000'):
        scenario.load(write(tmp_path, STEP.replace('  bore_m: 0.025', '  bore_m: 1' + '0' * 400)))
    with pytest.raises(ScenarioError, match='not valid YAML: a value no Python type holds'):
        scenario.load(write(tmp_path, STEP.replace('seed: 1', 'seed: 1' + '0' * 5000)))


def test_yaml_nested_deeper_than_the_bound_is_refused_before_it_is_built(tmp_path: Path) -> None:
    deep = STEP + 'controller:\n  k: ' + '[' * 2000 + ']' * 2000 + '\n'
    with pytest.raises(ScenarioError, match=f'nested deeper than the {MAX_YAML_DEPTH} levels'):
        scenario.load(write(tmp_path, deep))
    within = STEP + 'controller:\n  k: ' + '[' * (MAX_YAML_DEPTH - 2) + ']' * (MAX_YAML_DEPTH - 2) + '\n'
    assert scenario.load(write(tmp_path, within)).controller_overrides['k'] is not None


def test_a_yaml_file_larger_than_the_bound_is_refused(tmp_path: Path) -> None:
    padded = STEP + ('# ' + 'x' * 1000 + '\n') * (MAX_YAML_BYTES // 1000)  # a valid scenario, a comment of 1 MiB
    with pytest.raises(ScenarioError, match=r'larger than the 1 MiB a scenario file may be \(it holds 1 MiB\)'):
        scenario.load(write(tmp_path, padded))


# --- the loader against generated structure: every key of the schema, nesting, huge and tiny numbers, wrong types

_BASES = [YAML(typ='safe', pure=True).load(STEP)]
_BASES.append({**_BASES[0], 'reference': {'type': 'sine', 'offset_pa': 300000.0, 'amplitude_pa': 50000.0,
                                          'frequency_hz': 0.5, 'start_s': 1.0},
               'motion': {'type': 'none'}})
_BASES.append({**_BASES[0], 'reference': {'type': 'csv', 'path': 'ref.csv'},
               'motion': {'type': 'csv', 'path': 'motion.csv'}, 'controller': {'k_p_per_s': 40.0}})
_SECTIONS = {'plant': [f.name for f in dataclasses.fields(PlantParams)],
             'reference': sorted({k for keys in scenario.REFERENCE_FIELDS.values() for k in keys} | {'type'}),
             'motion': sorted({k for keys in scenario.MOTION_FIELDS.values() for k in keys} | {'type'}),
             'metrics': ['start_s'], 'controller': ['k_p_per_s', 'eta_pa', 'cq_initial']}
KEYS = [(key,) for key in scenario.TOP_LEVEL] + [(s, k) for s, keys in _SECTIONS.items() for k in keys]
"""Every key of the schema, as (top-level key,) or (section, key)."""
NAMES = set(scenario.TOP_LEVEL) | {k for keys in _SECTIONS.values() for k in keys}


def nested(depth: int, leaf: object) -> object:
    """``leaf`` inside ``depth`` levels of alternating sequences and mappings."""
    for level in range(depth):
        leaf = [leaf] if level % 2 else {'k': leaf}
    return leaf


@dataclasses.dataclass(frozen=True)
class Deep:
    """A value of ``depth`` nested flow sequences, written into the text after the dump (a dumper
    recurses as a loader does): ``[[[...]]]``, as deep as 2000 levels."""

    depth: int

    @property
    def placeholder(self) -> str:
        return f'DEEP_{self.depth}_LEVELS'

    @property
    def text(self) -> str:
        return '[' * self.depth + ']' * self.depth


_numbers = st.one_of(
    st.integers(min_value=-10**400, max_value=10**400), st.floats(),
    st.floats(min_value=-1e7, max_value=1e7),  # around the physical ranges
    st.sampled_from([0, -0.0, 5e-324, 1e-300, 1e-9, 1e308, 2**63, 2**64, 86400.0, 86400.1, 100000.0, 0.5]))
_leaves = st.one_of(_numbers, st.text(max_size=12), st.booleans(), st.none(), st.binary(max_size=6), st.dates(),
                    st.sampled_from(['step', 'sine', 'csv', 'none', 'back_and_forth', '']))
_values = st.one_of(
    _leaves,
    st.recursive(_leaves, lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=4), inner,
                                                                                      max_size=3), max_leaves=8),
    st.builds(nested, st.integers(min_value=1, max_value=3 * MAX_YAML_DEPTH), _leaves),
    st.builds(Deep, st.integers(min_value=1, max_value=2000)))
_edits = st.lists(st.tuples(st.sampled_from(KEYS), st.sampled_from(['set', 'delete', 'beside']), _values),
                  min_size=1, max_size=4)


def edited(base: dict[str, Any], edits: list[tuple[tuple[str, ...], str, object]]) -> Any:
    """``base`` with each edit: a key set to a value, deleted, or an unknown key put beside it."""
    doc = copy.deepcopy(base)
    for key, action, value in edits:
        where = doc
        if len(key) == 2:
            if not isinstance(doc.get(key[0]), dict):
                doc[key[0]] = {}
            where = doc[key[0]]
        value = value.placeholder if isinstance(value, Deep) else value
        if action == 'set':
            where[key[-1]] = value
        elif action == 'delete':
            where.pop(key[-1], None)
        else:
            where[f'{key[-1]}_typo'] = value
    return doc


def assert_valid(sc: scenario.Scenario) -> None:
    """What every loaded scenario holds: a run of whole periods, a plant that validates, windows inside the run."""
    assert isinstance(sc.name, str) and sc.name
    assert scenario.MIN_RATE_HZ <= sc.control_rate_hz <= scenario.MAX_RATE_HZ
    assert 0.0 < sc.duration_s <= scenario.MAX_DURATION_S and sc.steps >= 1
    assert isinstance(sc.seed, int) and sc.seed >= 0
    param_spec.validate(sc.plant)
    assert 0.0 <= sc.metrics_start_s <= (sc.steps - 1) * sc.period_s
    assert sc.reference_spec['type'] in scenario.REFERENCE_FIELDS
    if sc.reference_spec['type'] != 'csv':
        for t in (0.0, sc.metrics_start_s, sc.duration_s):
            assert all(math.isfinite(v) for v in sc.reference().sample(t))
    interval = sc.motion_interval()
    assert interval is None or 0.0 <= interval[0] < interval[1] <= sc.duration_s


@settings(max_examples=300, deadline=2000, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(base=st.sampled_from(_BASES), edits=_edits, tail=st.sampled_from(['', '', '', '\n: x\n', '\n- [1, {a: \n']))
def test_generated_structure_is_a_valid_scenario_or_one_sentence_naming_the_file(
        tmp_path: Path, base: dict[str, Any], edits: list[tuple[tuple[str, ...], str, object]], tail: str) -> None:
    path = tmp_path / 'generated.yaml'
    dumped = io.StringIO()
    YAML(typ='safe', pure=True).dump(edited(base, edits), dumped)
    text = dumped.getvalue()
    for deep in {value for _, _, value in edits if isinstance(value, Deep)}:
        text = text.replace(deep.placeholder, deep.text)
    path.write_text(text + tail)
    try:
        sc = scenario.load(path)
    except ScenarioError as exc:
        said = str(exc)
        event(f'refused: {said.removeprefix(str(path)).split()[1]}')
        assert said.startswith(f'{path}') and '\n' not in said, said
        assert 'YAML' in said or any(name in said for name in NAMES), said  # names the key (or the YAML bound)
        return
    event('loaded')
    assert_valid(sc)

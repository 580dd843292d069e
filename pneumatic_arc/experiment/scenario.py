"""Scenario files (YAML 1.2): strict loading into typed objects.

Keys (DESIGN.md, "Scenarios and metrics"): ``name``, ``duration``, ``control_rate``, ``seed``,
``plant:`` (PlantParams overrides), ``reference:``, ``motion:``, ``controller:`` (overrides of
the selected controller's parameters), ``metrics:``. An unknown key, a missing field or an
impossible value raises :class:`ScenarioError` naming the key and the file.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ruamel.yaml import YAML
from ruamel.yaml.error import YAMLError

from plant_sim.param_spec import ParameterError, with_overrides
from plant_sim.params import PlantParams
from pneumatic_arc.experiment.trajectories import (
    CsvReference,
    Reference,
    SineReference,
    StepReference,
    TrajectoryError,
    read_table,
)


class ScenarioError(ValueError):
    """A scenario file a user supplied is unusable; the message names the file and key."""


REFERENCE_FIELDS = {
    'step': ('initial_pa', 'final_pa', 'time_s', 'bandwidth_hz'),
    'sine': ('offset_pa', 'amplitude_pa', 'frequency_hz', 'start_s'),
    'csv': ('path',),
}
MOTION_FIELDS = {
    'none': (),
    'back_and_forth': ('start_s', 'end_s', 'travel_m'),
    'csv': ('path',),
}
TOP_LEVEL = ('name', 'duration', 'control_rate', 'seed', 'plant', 'reference', 'motion', 'controller', 'metrics')
REQUIRED = ('name', 'duration', 'control_rate', 'seed', 'reference', 'motion')


@dataclass(frozen=True)
class Scenario:
    """A loaded, validated scenario."""

    name: str
    duration_s: float
    control_rate_hz: float
    seed: int
    plant: PlantParams
    reference_spec: Mapping[str, Any]
    motion_spec: Mapping[str, Any]
    controller_overrides: Mapping[str, Any] = field(default_factory=dict)
    metrics_start_s: float = 0.0
    path: Path = Path('<memory>')

    @property
    def period_s(self) -> float:
        """Control period [s]."""
        return 1.0 / self.control_rate_hz

    @property
    def steps(self) -> int:
        """Number of control periods."""
        return round(self.duration_s * self.control_rate_hz)

    def reference(self) -> Reference:
        """The desired chamber B pressure trajectory."""
        spec = self.reference_spec
        kind = spec['type']
        if kind == 'step':
            return StepReference(spec['initial_pa'], spec['final_pa'], spec['time_s'], spec['bandwidth_hz'])
        if kind == 'sine':
            return SineReference(spec['offset_pa'], spec['amplitude_pa'], spec['frequency_hz'], spec['start_s'])
        table = self.path.parent / spec['path']
        try:
            times, pressures = read_table(table, ('time_s', 'pressure_pa'), lo=1e3, hi=self.plant.supply_pressure_pa)
        except TrajectoryError as exc:
            msg = f'{self.path}: reference.path: {exc}'
            raise ScenarioError(msg) from None
        return CsvReference(times, pressures)

    def is_step(self) -> bool:
        """True for a step reference (which has a steady-state window)."""
        return self.reference_spec['type'] == 'step'

    def motion_interval(self) -> tuple[float, float] | None:
        """(start, end) of the open-loop motion [s], if any."""
        spec = self.motion_spec
        if spec['type'] == 'back_and_forth':
            return float(spec['start_s']), float(spec['end_s'])
        return None


def _number(section: Mapping[str, Any], key: str, where: str, *, lo: float | None = None,
            hi: float | None = None, lo_open: bool = False) -> float:
    value = section[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        msg = f'{where}.{key} must be a finite number, not {value!r}.'
        raise ScenarioError(msg)
    if lo is not None and (value < lo or (lo_open and value <= lo)):
        msg = f'{where}.{key} = {value:g} is impossible: it must be {">" if lo_open else ">="} {lo:g}.'
        raise ScenarioError(msg)
    if hi is not None and value > hi:
        msg = f'{where}.{key} = {value:g} is impossible: it must be <= {hi:g}.'
        raise ScenarioError(msg)
    return float(value)


def _section(data: Mapping[str, Any], key: str, where: str, kinds: Mapping[str, tuple[str, ...]]) -> dict[str, Any]:
    section = data[key]
    if not isinstance(section, Mapping):
        msg = f'{where}: {key} must be a mapping with a "type".'
        raise ScenarioError(msg)
    kind = section.get('type')
    if not isinstance(kind, str) or kind not in kinds:
        msg = f'{where}: {key}.type must be one of {", ".join(kinds)}, not {kind!r}.'
        raise ScenarioError(msg)
    expected = kinds[kind]
    for k in section:
        if k != 'type' and k not in expected:
            msg = f'{where}: unknown key {key}.{k} for type {kind} (expected: {", ".join(expected) or "none"}).'
            raise ScenarioError(msg)
    for k in expected:
        if k not in section:
            msg = f'{where}: {key}.{k} is missing (type {kind} needs {", ".join(expected)}).'
            raise ScenarioError(msg)
    return dict(section)


def parse(data: Any, path: Path) -> Scenario:
    """Validate a parsed YAML document; ``path`` names the file in every error."""
    where = str(path)
    if not isinstance(data, Mapping):
        msg = f'{where}: a scenario must be a YAML mapping of {", ".join(TOP_LEVEL)}.'
        raise ScenarioError(msg)
    for key in data:
        if key not in TOP_LEVEL:
            msg = f'{where}: unknown key {key!r} (known: {", ".join(TOP_LEVEL)}).'
            raise ScenarioError(msg)
    for key in REQUIRED:
        if key not in data:
            msg = f'{where}: {key} is missing.'
            raise ScenarioError(msg)
    if not isinstance(data['name'], str) or not data['name']:
        msg = f'{where}: name must be a non-empty string.'
        raise ScenarioError(msg)
    duration = _number(data, 'duration', where, lo=0.0, lo_open=True, hi=86400.0)
    rate = _number(data, 'control_rate', where, lo=1.0, hi=100000.0)
    seed = data['seed']
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        msg = f'{where}: seed must be a non-negative integer, not {seed!r}.'
        raise ScenarioError(msg)
    plant_overrides = data.get('plant') or {}
    if not isinstance(plant_overrides, Mapping):
        msg = f'{where}: plant must be a mapping of plant parameters.'
        raise ScenarioError(msg)
    try:
        plant = with_overrides(PlantParams(), dict(plant_overrides), f'{where}: plant')
    except ParameterError as exc:
        text = str(exc)
        msg = text if text.startswith(where) else f'{where}: plant: {text}'
        raise ScenarioError(msg) from None
    reference = _section(data, 'reference', where, REFERENCE_FIELDS)
    p_lo, p_hi = plant.ambient_pressure_pa * 0.5, plant.supply_pressure_pa
    if reference['type'] == 'step':
        for key in ('initial_pa', 'final_pa'):
            _number(reference, key, f'{where}: reference', lo=p_lo, hi=p_hi)
        _number(reference, 'time_s', f'{where}: reference', lo=0.0, hi=duration)
        _number(reference, 'bandwidth_hz', f'{where}: reference', lo=0.0, lo_open=True, hi=rate / 2)
    elif reference['type'] == 'sine':
        offset = _number(reference, 'offset_pa', f'{where}: reference', lo=p_lo, hi=p_hi)
        amplitude = _number(reference, 'amplitude_pa', f'{where}: reference', lo=0.0)
        if offset - amplitude < p_lo or offset + amplitude > p_hi:
            msg = (f'{where}: reference: offset_pa +- amplitude_pa must stay within [{p_lo:g}, {p_hi:g}] Pa '
                   '(above vacuum, below the supply).')
            raise ScenarioError(msg)
        _number(reference, 'frequency_hz', f'{where}: reference', lo=0.0, hi=rate / 2)
        _number(reference, 'start_s', f'{where}: reference', lo=0.0)
    elif not isinstance(reference['path'], str):
        msg = f'{where}: reference.path must be a file path.'
        raise ScenarioError(msg)
    motion = _section(data, 'motion', where, MOTION_FIELDS)
    if motion['type'] == 'back_and_forth':
        start = _number(motion, 'start_s', f'{where}: motion', lo=0.0)
        end = _number(motion, 'end_s', f'{where}: motion', lo=0.0)
        if not start < end <= duration:
            msg = f'{where}: motion needs start_s < end_s <= duration ({start:g}, {end:g}, {duration:g}).'
            raise ScenarioError(msg)
        room = plant.stroke_m - plant.initial_position_m
        _number(motion, 'travel_m', f'{where}: motion', lo=0.0, hi=room)
    elif motion['type'] == 'csv' and not isinstance(motion['path'], str):
        msg = f'{where}: motion.path must be a file path.'
        raise ScenarioError(msg)
    controller = data.get('controller') or {}
    if not isinstance(controller, Mapping):
        msg = f'{where}: controller must be a mapping of controller parameters.'
        raise ScenarioError(msg)
    metrics = data.get('metrics') or {}
    if not isinstance(metrics, Mapping) or any(k != 'start_s' for k in metrics):
        msg = f'{where}: metrics accepts only start_s.'
        raise ScenarioError(msg)
    metrics_start = _number(metrics, 'start_s', f'{where}: metrics', lo=0.0, hi=duration) if metrics else 0.0
    return Scenario(data['name'], duration, rate, seed, plant, reference, motion, dict(controller), metrics_start,
                    path)


def load(path: str | Path) -> Scenario:
    """Read and validate a scenario file."""
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        msg = f'{path}: no such scenario file.'
        raise ScenarioError(msg) from None
    except (OSError, UnicodeDecodeError) as exc:
        msg = f'{path}: cannot read it ({exc}).'
        raise ScenarioError(msg) from None
    try:
        data = YAML(typ='safe', pure=True).load(text)
    except YAMLError as exc:
        msg = f'{path}: not valid YAML: {exc}'.replace('\n', ' ')
        raise ScenarioError(msg) from None
    return parse(data, path)

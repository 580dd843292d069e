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

from ruamel.yaml.error import YAMLError

from plant_sim.param_spec import ParameterError, with_overrides
from plant_sim.params import PlantParams
from pneumatic_arc.bounds import MAX_YAML_BYTES, InputBoundError, load_yaml, read_text
from pneumatic_arc.evaluation.motion_metrics import MoveWindow
from pneumatic_arc.experiment.trajectories import (
    ConstantReference,
    CsvReference,
    Reference,
    SineReference,
    StepReference,
    StiffnessReference,
    TrajectoryError,
    read_table,
)


class ScenarioError(ValueError):
    """A scenario file a user supplied is unusable; the message names the file and key."""


REFERENCE_FIELDS = {
    'step': ('initial_pa', 'final_pa', 'time_s', 'bandwidth_hz'),
    'sine': ('offset_pa', 'amplitude_pa', 'frequency_hz', 'start_s'),
    'csv': ('path',),
    'constant': ('pressure_pa',),
    'stiffness': ('initial_n_per_m', 'final_n_per_m', 'time_s', 'bandwidth_hz'),
}
REFERENCE_OPTIONAL = {'stiffness': ('polytropic_index', 'difference_time_constant_s')}
DEFAULT_POLYTROPIC_INDEX = 1.2
"""n of the stiffness k = n A^2 (p_a/V_a + p_b/V_b) where the scenario gives none: Eq. (1)'s a."""
DEFAULT_DIFFERENCE_TIME_CONSTANT_S = 0.02
"""tau_d of the stiffness reference where the scenario gives none (:mod:`pneumatic_arc.control.stiffness`)."""
MOTION_FIELDS = {
    'none': (),
    'back_and_forth': ('start_s', 'end_s', 'travel_m'),
    'points': ('start_s', 'jerk_m_per_s3', 'moves'),
    'sine': ('offset_m', 'amplitude_m', 'frequency_hz', 'start_s', 'ramp_s'),
    'position_csv': ('path',),
    'csv': ('path',),
}
MOTION_OPTIONAL = ('min_position_m', 'max_position_m')
"""The software end positions a position reference may set (default: the stroke's ends)."""
MOVE_FIELDS = ('target_m', 'speed_m_per_s', 'acceleration_m_per_s2', 'dwell_s')
MAX_MOVES = 10000
"""Most moves a ``points`` motion may list."""
START_TOLERANCE_M = 1e-6
"""How far a sine's offset or a position table's first row may lie from where the carriage starts."""
MAX_DURATION_S = 86400.0
"""Longest run a scenario may ask for: a day (what it costs is checked before it starts,
:mod:`pneumatic_arc.experiment.footprint`)."""
MIN_RATE_HZ, MAX_RATE_HZ = 1.0, 100000.0
"""The control rates a scenario may ask for [Hz]."""
PERIOD_TOLERANCE = 1e-5
"""How far below one whole period a duration may fall and still count as one (1/3 s written 0.333333)."""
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
        if kind == 'constant':
            return ConstantReference(spec['pressure_pa'])
        if kind == 'stiffness':
            return StiffnessReference(spec['initial_n_per_m'], spec['final_n_per_m'], spec['time_s'],
                                      spec['bandwidth_hz'], spec.get('polytropic_index', DEFAULT_POLYTROPIC_INDEX),
                                      spec.get('difference_time_constant_s', DEFAULT_DIFFERENCE_TIME_CONSTANT_S))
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

    def motion_moves(self) -> list[MoveWindow]:
        """Each point-to-point move's windows (:class:`~pneumatic_arc.evaluation.motion_metrics.MoveWindow`);
        none for another motion."""
        from pneumatic_arc.experiment.motion import make_motion

        if self.motion_spec['type'] != 'points':
            return []
        times = make_motion(self).moves
        targets = [float(m['target_m']) for m in self.motion_spec['moves']]
        origins = [self.plant.initial_position_m, *targets[:-1]]
        ends = [start for start, _ in times[1:]] + [self.duration_s]
        return [MoveWindow(start, stop, end, target, 1.0 if target >= origin else -1.0)
                for (start, stop), end, target, origin in zip(times, ends, targets, origins, strict=True)]

    def stiffness_geometry(self) -> tuple[float, float, float, float] | None:
        """(n, A [m^2], V_0 [m^3], L [m]) of the stiffness the reference sets; None for a pressure reference."""
        if self.reference_spec['type'] != 'stiffness':
            return None
        p = self.plant
        return (float(self.reference_spec.get('polytropic_index', DEFAULT_POLYTROPIC_INDEX)), p.piston_area_m2,
                p.dead_volume_m3, p.stroke_m)

    def motion_interval(self) -> tuple[float, float] | None:
        """(start, end) of the motion [s], if any (:func:`~pneumatic_arc.experiment.motion.motion_window`)."""
        from pneumatic_arc.experiment.motion import make_motion, motion_window

        if self.motion_spec['type'] in ('none', 'csv'):
            return None
        return motion_window(make_motion(self), self.duration_s)


def _finite(value: object) -> float | None:
    """``value`` as a float if it is a finite number (not a bool), else None (an integer past any float too)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    try:
        number = float(value)
    except OverflowError:
        return None
    return number if math.isfinite(number) else None


def _number(section: Mapping[str, Any], key: str, where: str, *, within: str = '', lo: float | None = None,
            hi: float | None = None, lo_open: bool = False) -> float:
    """``section[key]`` as a finite float within [lo, hi]; the error names the file ``where`` and
    the key (``within.key`` for a key of the section ``within``)."""
    label = f'{where}: {within}.{key}' if within else f'{where}: {key}'
    value = _finite(section[key])
    if value is None:
        msg = f'{label} must be a finite number, not {section[key]!r}.'
        raise ScenarioError(msg)
    if lo is not None and (value < lo or (lo_open and value <= lo)):
        msg = f'{label} = {value:g} is impossible: it must be {">" if lo_open else ">="} {lo:g}.'
        raise ScenarioError(msg)
    if hi is not None and value > hi:
        msg = f'{label} = {value:g} is impossible: it must be <= {hi:g}.'
        raise ScenarioError(msg)
    return value


def _section(data: Mapping[str, Any], key: str, where: str, kinds: Mapping[str, tuple[str, ...]],
             optional: Mapping[str, tuple[str, ...]] | None = None) -> dict[str, Any]:
    section = data[key]
    if not isinstance(section, Mapping):
        msg = f'{where}: {key} must be a mapping with a "type".'
        raise ScenarioError(msg)
    kind = section.get('type')
    if not isinstance(kind, str) or kind not in kinds:
        msg = f'{where}: {key}.type must be one of {", ".join(kinds)}, not {kind!r}.'
        raise ScenarioError(msg)
    expected = kinds[kind]
    allowed = (*expected, *(optional or {}).get(kind, ()))
    for k in section:
        if k != 'type' and k not in allowed:
            msg = f'{where}: unknown key {key}.{k} for type {kind} (expected: {", ".join(allowed) or "none"}).'
            raise ScenarioError(msg)
    for k in expected:
        if k not in section:
            msg = f'{where}: {key}.{k} is missing (type {kind} needs {", ".join(expected)}).'
            raise ScenarioError(msg)
    return dict(section)


def _mapping(data: Mapping[str, Any], key: str, where: str, what: str) -> Mapping[str, Any]:
    """The optional section ``key`` (empty when absent or left blank); anything but a mapping is an error."""
    section = data.get(key)
    if section is None:
        return {}
    if not isinstance(section, Mapping):
        msg = f'{where}: {key} must be a mapping of {what}, not {type(section).__name__}.'
        raise ScenarioError(msg)
    return section


def _timing(data: Mapping[str, Any], where: str) -> tuple[float, float]:
    """(duration [s], control rate [Hz]): a run of at least one whole control period."""
    duration = _number(data, 'duration', where, lo=0.0, lo_open=True, hi=MAX_DURATION_S)
    rate = _number(data, 'control_rate', where, lo=MIN_RATE_HZ, hi=MAX_RATE_HZ)
    if duration * rate < 1.0 - PERIOD_TOLERANCE:
        msg = (f'{where}: duration = {duration:g} s is shorter than one control period ({1.0 / rate:g} s at '
               f'control_rate {rate:g} Hz): make it at least one period.')
        raise ScenarioError(msg)
    return duration, rate


def _plant(data: Mapping[str, Any], where: str) -> PlantParams:
    try:
        return with_overrides(PlantParams(), dict(_mapping(data, 'plant', where, 'plant parameters')),
                              f'{where}: plant')
    except ParameterError as exc:
        text = str(exc)
        msg = text if text.startswith(where) else f'{where}: plant: {text}'
        raise ScenarioError(msg) from None


def _reference(data: Mapping[str, Any], where: str, plant: PlantParams, duration: float,
               rate: float) -> dict[str, Any]:
    reference = _section(data, 'reference', where, REFERENCE_FIELDS, REFERENCE_OPTIONAL)
    p_lo, p_hi = plant.ambient_pressure_pa * 0.5, plant.supply_pressure_pa
    if reference['type'] == 'step':
        for key in ('initial_pa', 'final_pa'):
            _number(reference, key, where, within='reference', lo=p_lo, hi=p_hi)
        _number(reference, 'time_s', where, within='reference', lo=0.0, hi=duration)
        _number(reference, 'bandwidth_hz', where, within='reference', lo=0.0, lo_open=True, hi=rate / 2)
    elif reference['type'] == 'sine':
        offset = _number(reference, 'offset_pa', where, within='reference', lo=p_lo, hi=p_hi)
        amplitude = _number(reference, 'amplitude_pa', where, within='reference', lo=0.0)
        if offset - amplitude < p_lo or offset + amplitude > p_hi:
            msg = (f'{where}: reference: offset_pa +- amplitude_pa must stay within [{p_lo:g}, {p_hi:g}] Pa '
                   '(above vacuum, below the supply).')
            raise ScenarioError(msg)
        _number(reference, 'frequency_hz', where, within='reference', lo=0.0, hi=rate / 2)
        _number(reference, 'start_s', where, within='reference', lo=0.0)
    elif reference['type'] == 'constant':
        _number(reference, 'pressure_pa', where, within='reference', lo=p_lo, hi=p_hi)
    elif reference['type'] == 'stiffness':
        for key in ('initial_n_per_m', 'final_n_per_m'):
            _number(reference, key, where, within='reference', lo=0.0, lo_open=True, hi=1e9)
        _number(reference, 'time_s', where, within='reference', lo=0.0, hi=duration)
        _number(reference, 'bandwidth_hz', where, within='reference', lo=0.0, lo_open=True, hi=rate / 2)
        if 'polytropic_index' in reference:
            _number(reference, 'polytropic_index', where, within='reference', lo=1.0, hi=1.7)
        if 'difference_time_constant_s' in reference:
            _number(reference, 'difference_time_constant_s', where, within='reference', lo=0.0, hi=10.0)
    elif not isinstance(reference['path'], str) or not reference['path']:
        msg = f'{where}: reference.path must be a file path.'
        raise ScenarioError(msg)
    return reference


def _motion(data: Mapping[str, Any], where: str, plant: PlantParams, duration: float, rate: float) -> dict[str, Any]:
    motion = _section(data, 'motion', where, MOTION_FIELDS, {t: MOTION_OPTIONAL for t in _POSITION_TYPES})
    kind = motion['type']
    if kind in _POSITION_TYPES:
        _limits(motion, where, plant)
    if kind == 'back_and_forth':
        start = _number(motion, 'start_s', where, within='motion', lo=0.0)
        end = _number(motion, 'end_s', where, within='motion', lo=0.0)
        if not start < end <= duration:
            msg = f'{where}: motion needs start_s < end_s <= duration ({start:g}, {end:g}, {duration:g}).'
            raise ScenarioError(msg)
        room = plant.stroke_m - plant.initial_position_m
        _number(motion, 'travel_m', where, within='motion', lo=0.0, hi=room)
    elif kind == 'points':
        _number(motion, 'start_s', where, within='motion', lo=0.0, hi=duration)
        _number(motion, 'jerk_m_per_s3', where, within='motion', lo=0.0, lo_open=True, hi=1e6)
        motion['moves'] = _moves(motion['moves'], where, plant)
    elif kind == 'sine':
        offset = _number(motion, 'offset_m', where, within='motion', lo=0.0, hi=plant.stroke_m)
        _number(motion, 'amplitude_m', where, within='motion', lo=0.0, hi=plant.stroke_m)
        _number(motion, 'frequency_hz', where, within='motion', lo=0.0, lo_open=True, hi=rate / 2)
        start = _number(motion, 'start_s', where, within='motion', lo=0.0)
        if not start < duration:
            msg = f'{where}: motion.start_s = {start:g} s must lie before the run ends ({duration:g} s).'
            raise ScenarioError(msg)
        _number(motion, 'ramp_s', where, within='motion', lo=0.0, hi=duration)
        _starts_at(offset, 'motion.offset_m', where, plant)
    elif kind in ('csv', 'position_csv') and (not isinstance(motion['path'], str) or not motion['path']):
        msg = f'{where}: motion.path must be a file path.'
        raise ScenarioError(msg)
    return motion


_POSITION_TYPES = ('back_and_forth', 'points', 'sine', 'position_csv')


def _limits(motion: dict[str, Any], where: str, plant: PlantParams) -> None:
    """The software end positions: within the stroke, the lower below the upper, the start between them."""
    lo = _number(motion, 'min_position_m', where, within='motion', lo=0.0, hi=plant.stroke_m) \
        if 'min_position_m' in motion else 0.0
    hi = _number(motion, 'max_position_m', where, within='motion', lo=0.0, hi=plant.stroke_m) \
        if 'max_position_m' in motion else plant.stroke_m
    if not lo < hi:
        msg = f'{where}: motion.min_position_m = {lo:g} m must be below motion.max_position_m = {hi:g} m.'
        raise ScenarioError(msg)
    if not lo <= plant.initial_position_m <= hi:
        msg = (f'{where}: plant.initial_position_m = {plant.initial_position_m:g} m lies outside the software end '
               f'positions motion.min_position_m .. motion.max_position_m ({lo:g} .. {hi:g} m).')
        raise ScenarioError(msg)


def _starts_at(position: float, key: str, where: str, plant: PlantParams) -> None:
    """A reference that starts at ``position`` starts where the carriage rests."""
    if abs(position - plant.initial_position_m) > START_TOLERANCE_M:
        msg = (f'{where}: {key} = {position:g} m is not where the carriage starts (plant.initial_position_m = '
               f'{plant.initial_position_m:g} m): the motion starts from rest there.')
        raise ScenarioError(msg)


def _moves(moves: object, where: str, plant: PlantParams) -> list[dict[str, float]]:
    """motion.moves: a list of 1..MAX_MOVES mappings of exactly MOVE_FIELDS, each a number in its range."""
    if not isinstance(moves, list) or not 1 <= len(moves) <= MAX_MOVES:
        msg = (f'{where}: motion.moves must be a list of 1 to {MAX_MOVES} moves, each a mapping of '
               f'{", ".join(MOVE_FIELDS)}.')
        raise ScenarioError(msg)
    checked = []
    bounds = {'target_m': (0.0, plant.stroke_m, False), 'speed_m_per_s': (0.0, 10.0, True),
              'acceleration_m_per_s2': (0.0, 1000.0, True), 'dwell_s': (0.0, MAX_DURATION_S, False)}
    for i, move in enumerate(moves):
        label = f'moves[{i}]'
        if not isinstance(move, Mapping) or set(move) != set(MOVE_FIELDS):
            given = ', '.join(map(str, move)) if isinstance(move, Mapping) else type(move).__name__
            msg = f'{where}: motion.{label} must be a mapping of exactly {", ".join(MOVE_FIELDS)}, not {given}.'
            raise ScenarioError(msg)
        checked.append({k: _number(move, k, where, within=f'motion.{label}', lo=bounds[k][0], hi=bounds[k][1],
                                   lo_open=bounds[k][2]) for k in MOVE_FIELDS})
    return checked


def _check_motion(sc: Scenario) -> None:
    """What needs the motion reference built: a table's first row at the start, the moves within the run,
    no period's x_d past the software end positions."""
    from pneumatic_arc.experiment.motion import check_limits, make_motion, motion_window

    where = str(sc.path)
    kind = sc.motion_spec['type']
    if kind not in _POSITION_TYPES:
        return
    reference = make_motion(sc)
    if kind == 'position_csv':
        _starts_at(float(reference.values[1]), 'the first row of motion.path', where, sc.plant)
    window = motion_window(reference, sc.duration_s)
    if kind == 'points' and window is not None and window[1] > sc.duration_s:
        msg = (f'{where}: motion.moves end at {window[1]:.3f} s, after the run (duration = {sc.duration_s:g} s): '
               'lengthen duration or shorten the moves.')
        raise ScenarioError(msg)
    outside = check_limits(reference, sc.steps, sc.period_s)
    if outside is not None:
        lo, hi = reference.limits_m
        msg = (f'{where}: the motion reference reaches x_d = {outside[1]:.6g} m at {outside[0] * sc.period_s:.3f} s, '
               f'past the software end positions motion.min_position_m .. motion.max_position_m ({lo:g} .. {hi:g} m).')
        raise ScenarioError(msg)


def _metrics_start(data: Mapping[str, Any], where: str, duration: float, rate: float) -> float:
    """metrics.start_s, which must leave at least the run's last period to measure."""
    metrics = _mapping(data, 'metrics', where, 'start_s')
    if any(k != 'start_s' for k in metrics):
        msg = f'{where}: metrics accepts only start_s.'
        raise ScenarioError(msg)
    if not metrics:
        return 0.0
    last = (round(duration * rate) - 1) * (1.0 / rate)  # the last period's time, as the runner computes it
    return _number(metrics, 'start_s', where, within='metrics', lo=0.0, hi=last)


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
    duration, rate = _timing(data, where)
    seed = data['seed']
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        msg = f'{where}: seed must be a non-negative integer, not {seed!r}.'
        raise ScenarioError(msg)
    plant = _plant(data, where)
    reference = _reference(data, where, plant, duration, rate)
    motion = _motion(data, where, plant, duration, rate)
    controller = _mapping(data, 'controller', where, 'controller parameters')
    metrics_start = _metrics_start(data, where, duration, rate)
    sc = Scenario(data['name'], duration, rate, seed, plant, reference, motion, dict(controller), metrics_start, path)
    _check_motion(sc)
    return sc


def parse_text(text: str, path: Path) -> Scenario:
    """A scenario from the text of a scenario file (a bag keeps one), read within the bounds of
    :mod:`pneumatic_arc.bounds`; ``path`` names it in every error."""
    try:
        data = load_yaml(text, path)
    except InputBoundError as exc:
        raise ScenarioError(str(exc)) from None
    except YAMLError as exc:
        msg = f'{path}: not valid YAML: {exc}'.replace('\n', ' ')
        raise ScenarioError(msg) from None
    return parse(data, path)


def load(path: str | Path) -> Scenario:
    """Read and validate a scenario file (at most :data:`~pneumatic_arc.bounds.MAX_YAML_BYTES`)."""
    path = Path(path)
    try:
        text = read_text(path, MAX_YAML_BYTES, 'a scenario file')
    except FileNotFoundError:
        msg = f'{path}: no such scenario file.'
        raise ScenarioError(msg) from None
    except InputBoundError as exc:
        raise ScenarioError(str(exc)) from None
    except (OSError, UnicodeDecodeError) as exc:
        msg = f'{path}: cannot read it ({exc}).'
        raise ScenarioError(msg) from None
    return parse_text(text, path)

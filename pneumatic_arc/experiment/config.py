"""Controller parameter files ``config/arc.yaml`` and ``config/pid.yaml`` (ROS 2 format).

One file per controller, each serving a node started alone (``--params-file``), a session and
the in-process runner: ``<node>: ros__parameters: {name: value}`` for the controller's node and
``kalman_node`` (the estimator is tuned with its controller: a faster filter suits ARC, a
quieter one the PID). The sections are the controllers' of the registry
(:mod:`pneumatic_arc.control.registry`) and the estimator's. Values are read into the typed
dataclasses, whose defaults are the only defaults in the code; a missing section or key keeps them.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ruamel.yaml.error import YAMLError

from plant_sim.param_spec import ParameterError, with_overrides
from pneumatic_arc import paths
from pneumatic_arc.bounds import MAX_YAML_BYTES, InputBoundError, load_yaml, read_text
from pneumatic_arc.control import registry, thermal_identification
from pneumatic_arc.control.arc import ArcParams
from pneumatic_arc.control.flow_model import FlowModelParams
from pneumatic_arc.control.motion_arc import MotionArcParams
from pneumatic_arc.control.motion_pid import MotionPidParams
from pneumatic_arc.control.open_loop import OpenLoopParams
from pneumatic_arc.control.pid import PidParams
from pneumatic_arc.estimation.kalman import KalmanParams

CONFIG_DIR = paths.config_dir()
DEFAULT_AREA_MAP = CONFIG_DIR / 'valve_area_map.yaml'
DEFAULT_FLOW_MODEL = CONFIG_DIR / 'flow_model.yaml'
SCENARIO_DIR = CONFIG_DIR / 'scenarios'


def session_file(controller: str) -> Path:
    """The shipped parameter file of a controller's session: config/<controller>.yaml (config/arc.yaml)."""
    return CONFIG_DIR / f'{controller}.yaml'


ESTIMATOR = 'kalman_node'
NODE_SECTIONS: dict[str, type] = {**{s.section: s.params for s in registry.REGISTRY.values()}, ESTIMATOR: KalmanParams}
"""The sections a session's parameter file may hold: every controller's and the estimator's."""


MODEL_FILE_KEYS = ('area_map_file', 'flow_model_file')
"""The model files a node reads beside its parameters: the valve area map and the flow model."""
MODEL_FILE_SECTIONS = ('arc_node', 'open_loop_node', 'motion_arc_node', 'motion_pid_node', ESTIMATOR)
"""The sections whose nodes declare :data:`MODEL_FILE_KEYS` (every node that inverts or predicts a
valve's flow); the in-process run takes each section's files for that node's part, as the node does."""


class ConfigError(ValueError):
    """A parameter file a user supplied is unusable; the message names file and key."""


@dataclass(frozen=True)
class ControllerConfig:
    """Parameters of every controller of the registry (a field each, by its name) and the Kalman filter."""

    arc: ArcParams = field(default_factory=ArcParams)
    pid: PidParams = field(default_factory=PidParams)
    kalman: KalmanParams = field(default_factory=KalmanParams)
    open_loop: OpenLoopParams = field(default_factory=OpenLoopParams)
    motion_arc: MotionArcParams = field(default_factory=MotionArcParams)
    motion_pid: MotionPidParams = field(default_factory=MotionPidParams)
    model_files: tuple[tuple[str, str, str], ...] = ()
    """(section, key of :data:`MODEL_FILE_KEYS`, path) a file gave; a section without one takes the
    run's default map and flow model."""

    def model_file(self, section: str, key: str) -> Path | None:
        """The ``key`` file the section ``section`` names, or None."""
        found = [path for s, k, path in self.model_files if (s, k) == (section, key)]
        return Path(found[-1]) if found else None

    def controller(self, name: str) -> Any:
        """The parameters of the controller ``name`` (:func:`registry.spec`)."""
        return getattr(self, registry.spec(name).name)

    def with_controller(self, name: str, params: Any) -> ControllerConfig:
        """This configuration with the parameters of the controller ``name`` replaced."""
        return dataclasses.replace(self, **{registry.spec(name).name: params})


def read_sections(path: Path) -> dict[str, dict[str, Any]]:
    """``{node: {param: value}}`` from a ROS 2 parameter file."""
    try:
        text = read_text(path, MAX_YAML_BYTES, 'a parameter file')
    except FileNotFoundError:
        msg = f'{path}: no such parameter file.'
        raise ConfigError(msg) from None
    except IsADirectoryError:
        msg = f'{path} is a directory, not a parameter file.'
        raise ConfigError(msg) from None
    except InputBoundError as exc:
        raise ConfigError(str(exc)) from None
    except UnicodeDecodeError as exc:
        msg = f'{path}: not a parameter file (not UTF-8 text: byte {exc.start} is 0x{exc.object[exc.start]:02x}).'
        raise ConfigError(msg) from None
    except OSError as exc:
        msg = f'{path}: cannot read it ({exc.strerror or exc}).'
        raise ConfigError(msg) from None
    return parse_sections(text, path)


def parse_sections(text: str, path: Path | str) -> dict[str, dict[str, Any]]:
    """``{node: {param: value}}`` from the text of a ROS 2 parameter file (``path`` names it in errors)."""
    try:
        data = load_yaml(text, path)
    except InputBoundError as exc:
        raise ConfigError(str(exc)) from None
    except YAMLError as exc:
        msg = f'{path}: not valid YAML: {exc}'.replace('\n', ' ')
        raise ConfigError(msg) from None
    if data is None:
        return {}
    if not isinstance(data, Mapping):
        msg = f'{path}: a parameter file maps node names to "ros__parameters".'
        raise ConfigError(msg)
    sections: dict[str, dict[str, Any]] = {}
    for node, body in data.items():
        if not isinstance(body, Mapping) or set(body) != {'ros__parameters'} or not isinstance(
                body['ros__parameters'], Mapping):
            msg = f'{path}: {node} must hold exactly one mapping "ros__parameters".'
            raise ConfigError(msg)
        sections[str(node)] = dict(body['ros__parameters'])
    return sections


def load(path: Path) -> ControllerConfig:
    """The controller parameters of a file; sections for other nodes are left to those nodes
    (parsed once a process while the file stays the same)."""
    try:
        stat = path.stat()
    except OSError:
        return from_sections(read_sections(path), path)  # read_sections says what is wrong
    return _load(path, stat.st_mtime_ns, stat.st_size)


@functools.lru_cache(maxsize=32)
def _load(path: Path, _mtime_ns: int, _size: int) -> ControllerConfig:
    """:func:`load` of ``path`` as it was at that modification time and size (the cache's key)."""
    return from_sections(read_sections(path), path)


def load_session(controller: str, motion: str) -> ControllerConfig:
    """The shipped parameters of a session with ``controller`` on valve B and ``motion`` on valve A:
    config/<controller>.yaml, then config/<motion>.yaml where it exists, as a session gives both to
    the nodes (a later file's keys override an earlier one's, as two ``--params-file`` do)."""
    return load_files([session_file(name) for name in (controller, motion)
                       if name == controller or session_file(name).exists()])


def load_files(paths: list[Path]) -> ControllerConfig:
    """The controller parameters of several files read as one (a later file's keys win)."""
    if len(paths) == 1:
        return load(paths[0])
    merged: dict[str, dict[str, Any]] = {}
    for path in paths:
        for node, values in read_sections(path).items():
            merged.setdefault(node, {}).update(values)
    return from_sections(merged, ' + '.join(map(str, paths)))


def from_sections(sections: dict[str, dict[str, Any]], path: Path | str) -> ControllerConfig:
    """ControllerConfig from parsed sections (see :func:`load`)."""
    values: dict[str, Any] = {}
    files: list[tuple[str, str, str]] = []
    for node, cls in NODE_SECTIONS.items():
        overrides = {k: v for k, v in sections.get(node, {}).items() if k != 'use_sim_time'}
        if node in MODEL_FILE_SECTIONS:
            for key in MODEL_FILE_KEYS:
                if key in overrides:
                    files.append((node, key, _model_path(overrides.pop(key), path, node, key)))
        try:
            values[node] = with_overrides(cls(), overrides, f'{path}: {node}')
        except ParameterError as exc:
            raise ConfigError(str(exc)) from None
    controllers = {s.name: values[s.section] for s in registry.REGISTRY.values()}
    return ControllerConfig(kalman=values[ESTIMATOR], model_files=tuple(files), **controllers)


def _model_path(value: Any, path: Path | str, node: str, key: str) -> str:
    """A model file's path as the node reads it (a non-empty string)."""
    if not isinstance(value, str) or not value:
        msg = f'{path}: {node}: {key} must be the path of a file (a string), not {value!r}.'
        raise ConfigError(msg)
    return value


def check_session_file(path: Path) -> ControllerConfig:
    """A session's parameter file (``experiment --config``), checked before any node starts: read as
    :func:`load` reads it for ``simulate --config`` (every key of the controllers' and the Kalman
    filter's sections a parameter of theirs, every value within its rules), and no section for a
    node the file does not reach: a session gives it to ``kalman_node`` and the controller's node,
    each reading its own section, so any other section would be settings no node reads."""
    config = load(path)
    for node in read_sections(path):
        if node not in NODE_SECTIONS:
            known = ', '.join(NODE_SECTIONS)
            msg = (f'{path}: the section {node!r} reaches no node of a session, which reads {known} from this '
                   "file, each its own section; the bridge's parameters go with --bridge-param.")
            raise ConfigError(msg)
    return config


def check_gives(path: Path, controller: str, flag: str) -> None:
    """ConfigError unless the file ``flag`` names for ``controller`` has that controller's section: a
    file that sets nothing for the node it is given to would run the node on the code's defaults."""
    section = registry.spec(controller).section
    sections = read_sections(path)
    if section not in sections:
        has = f"it has {', '.join(sections)}" if sections else 'it has none'
        msg = (f'{path}: {flag} gives {controller} its parameters, but the file has no {section} section '
               f'({has}); give {controller}\'s own file (config/{controller}.yaml) or add the '
               f'section "{section}: ros__parameters:".')
        raise ConfigError(msg)


def _yaml_scalar(value: object) -> str:
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, str):
        return f"'{value}'"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def write(path: Path, config: ControllerConfig, controller: str, header: str) -> None:
    """Write the controller's section, every field, and the estimator's, every field the controller's
    valve uses (:attr:`KalmanParams.VALVE_A_FIELDS` for valve A, the others for valve B), each with
    the model files the configuration names for it, under a comment header."""
    lines = [f'# {line}' if line else '#' for line in header.splitlines()]
    spec = registry.spec(controller)
    own = (spec.section, config.controller(controller))
    for node, obj in (own, (ESTIMATOR, config.kalman)):
        lines += [f'{node}:', '  ros__parameters:']
        for f in dataclasses.fields(obj):
            if obj is config.kalman and (f.name in KalmanParams.VALVE_A_FIELDS) != (spec.valve == 'a'):
                continue
            text = _yaml_scalar(getattr(obj, f.name))
            lines.append(f'    {f.name}: {text}  # [{f.metadata["unit"]}] {f.metadata["doc"]}')
        lines += [f'    {key}: {_yaml_scalar(str(config.model_file(node, key)))}' for key in MODEL_FILE_KEYS
                  if config.model_file(node, key) is not None]
    path.write_text('\n'.join(lines) + '\n')


def flow_model(path: Path | None = None) -> FlowModelParams:
    """The controller's flow model: FlowModelParams with the polytropic factors identified on the rig
    (config/flow_model.yaml, written by ``pneumatic-arc identify-thermal``)."""
    return thermal_identification.load(path if path is not None else DEFAULT_FLOW_MODEL)

"""The controller parameter file ``config/pneumatic_arc.yaml`` (ROS 2 parameter-file format).

One file serves a node started alone (``--params-file``), a session and the in-process runner:
``<node>: ros__parameters: {name: value}`` for ``arc_node``, ``pid_node`` and ``kalman_node``.
Values are read into the typed dataclasses (their defaults are the only defaults in the code).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ruamel.yaml import YAML
from ruamel.yaml.error import YAMLError

from plant_sim.param_spec import ParameterError, with_overrides
from pneumatic_arc.control.arc import ArcParams
from pneumatic_arc.control.pid import PidParams
from pneumatic_arc.estimation.kalman import KalmanParams

PACKAGE_ROOT = Path(__file__).resolve().parents[2]
DEFAULT_CONFIG = PACKAGE_ROOT / 'config' / 'pneumatic_arc.yaml'
DEFAULT_AREA_MAP = PACKAGE_ROOT / 'config' / 'valve_area_map.yaml'
NODE_SECTIONS = {'arc_node': ArcParams, 'pid_node': PidParams, 'kalman_node': KalmanParams}


class ConfigError(ValueError):
    """A parameter file a user supplied is unusable; the message names file and key."""


@dataclass(frozen=True)
class ControllerConfig:
    """Parameters of both controllers and the Kalman filter."""

    arc: ArcParams = field(default_factory=ArcParams)
    pid: PidParams = field(default_factory=PidParams)
    kalman: KalmanParams = field(default_factory=KalmanParams)


def read_sections(path: Path) -> dict[str, dict[str, Any]]:
    """``{node: {param: value}}`` from a ROS 2 parameter file."""
    try:
        data = YAML(typ='safe', pure=True).load(path.read_text())
    except FileNotFoundError:
        msg = f'{path}: no such parameter file.'
        raise ConfigError(msg) from None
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


def load(path: Path = DEFAULT_CONFIG) -> ControllerConfig:
    """The controller parameters of a file; sections for other nodes are left to those nodes."""
    sections = read_sections(path)
    values: dict[str, Any] = {}
    for node, cls in NODE_SECTIONS.items():
        overrides = {k: v for k, v in sections.get(node, {}).items() if k != 'use_sim_time'}
        try:
            values[node] = with_overrides(cls(), overrides, f'{path}: {node}')
        except ParameterError as exc:
            raise ConfigError(str(exc)) from None
    return ControllerConfig(values['arc_node'], values['pid_node'], values['kalman_node'])


def _yaml_scalar(value: object) -> str:
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, str):
        return f"'{value}'"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def write(path: Path, config: ControllerConfig, header: str) -> None:
    """Write all three sections, every field, with a comment header (where the values came from)."""
    lines = [f'# {line}' if line else '#' for line in header.splitlines()]
    for node, obj in (('arc_node', config.arc), ('pid_node', config.pid), ('kalman_node', config.kalman)):
        lines += [f'{node}:', '  ros__parameters:']
        for f in dataclasses.fields(obj):
            text = _yaml_scalar(getattr(obj, f.name))
            lines.append(f'    {f.name}: {text}  # [{f.metadata["unit"]}] {f.metadata["doc"]}')
    path.write_text('\n'.join(lines) + '\n')

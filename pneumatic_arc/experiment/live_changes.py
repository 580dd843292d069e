"""The parameters changed while a recorded session ran, each with the value it replaced.

A bag's ``/parameter_events`` say what was set, by which node and when
(:mod:`pneumatic_arc.bag.parameter_events`); the value it replaced comes from what the bag says the
session started with: the dataclass defaults of the nodes that have them (``arc_node``,
``pid_node``, ``kalman_node``), the parameter files the bag stores (``parameters_0``,
``parameters_1``, ...: a later file over an earlier one, a node's own section over a ``/**``
one), a node's declarations at start-up where the bag holds them (the values the node really
took), and then the changes before it. An old value nothing in the bag tells is None.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from pneumatic_arc.bag.parameter_events import ParameterUpdate, Value
from pneumatic_arc.experiment import config as config_file

_FILE_KEY = re.compile(r'parameters_(\d+)')


@dataclass(frozen=True)
class LiveChange:
    """One parameter set during the session."""

    time_s: float
    """Session time [s] the change arrived in (the first period its node answered with it)."""
    node: str
    """Fully qualified ('/arc_node')."""
    name: str
    old: Value | None
    """What it replaced (None: the bag does not say)."""
    new: Value | None
    """What it was set to (None: the parameter was deleted)."""

    @property
    def node_name(self) -> str:
        """The node's name without its namespace ('arc_node')."""
        return self.node.rsplit('/', 1)[-1]

    def setting(self) -> str:
        """'k_p_per_s = 80.0' (what a figure marks)."""
        return f'{self.name} = {_text(self.new, "(deleted)")}'

    def describe(self) -> str:
        """'0.601 s /arc_node k_p_per_s 22.5 -> 80.0'."""
        return f'{self.time_s:.3f} s {self.node} {self.name} {_text(self.old, "?")} -> {_text(self.new, "(deleted)")}'

    def as_dict(self) -> dict[str, Any]:
        """For strict JSON: arrays as lists."""
        return {'time_s': self.time_s, 'node': self.node, 'name': self.name,
                'old': list(self.old) if isinstance(self.old, tuple) else self.old,
                'new': list(self.new) if isinstance(self.new, tuple) else self.new}


def _text(value: Value | None, missing: str) -> str:
    if value is None:
        return missing
    if isinstance(value, tuple):
        return '[' + ', '.join(_text(v, missing) for v in value) + ']'
    return repr(value) if isinstance(value, (float, str)) else str(value)


def _plain(value: Any) -> Any:
    return tuple(value) if isinstance(value, list) else value


def starting_values(custom: Mapping[str, str]) -> dict[str, dict[str, Any]]:
    """{node name: {parameter: value}} as the session started, from the dataclass defaults and the
    parameter files in the bag's custom data (module docstring)."""
    values: dict[str, dict[str, Any]] = {
        node: {f.name: getattr(cls(), f.name) for f in dataclasses.fields(cls)}
        for node, cls in config_file.NODE_SECTIONS.items()}
    keys = sorted((int(m.group(1)), key) for key in custom if (m := _FILE_KEY.fullmatch(key)))
    for _, key in keys:
        sections = config_file.parse_sections(custom[key], f'the bag\'s {key}')
        for node, params in sorted(sections.items(), key=lambda item: item[0] != '/**'):  # /** first
            targets = list(values) if node == '/**' else [node.lstrip('/')]
            for target in targets:
                values.setdefault(target, {}).update({k: _plain(v) for k, v in params.items()})
    return values


def live_changes(custom: Mapping[str, str], updates: Sequence[ParameterUpdate]) -> list[LiveChange]:
    """Every change and deletion among ``updates``, with the value it replaced (module docstring)."""
    known = starting_values(custom)
    changes = []
    for u in updates:
        current = known.setdefault(u.node.lstrip('/'), {})
        if u.kind == 'declared':
            current[u.name] = u.value
            continue
        changes.append(LiveChange(u.time_s, u.node, u.name, current.get(u.name), u.value))
        if u.value is None:
            current.pop(u.name, None)
        else:
            current[u.name] = u.value
    return changes

"""What a bag's ``/parameter_events`` say, as plain values: every parameter declared, changed or
deleted during the session, with its node, at its bag time (session time: bag/event_time.py).

One rcl_interfaces/ParameterEvent holds what one set request did to one node (several parameters
when they were set together); here it is one :class:`ParameterUpdate` per parameter, in the
order of the bag. A node's declarations at start-up (``new_parameters``) come out as 'declared',
what a live ``ros2 param set`` did as 'changed'.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

Value = bool | int | float | str | tuple[bool, ...] | tuple[int, ...] | tuple[float, ...] | tuple[str, ...]
"""A parameter's value as Python has it (arrays as tuples)."""
Kind = Literal['declared', 'changed', 'deleted']

# rcl_interfaces/msg/ParameterType: the field of ParameterValue each type's value is in
_FIELDS = {1: 'bool_value', 2: 'integer_value', 3: 'double_value', 4: 'string_value', 5: 'byte_array_value',
           6: 'bool_array_value', 7: 'integer_array_value', 8: 'double_array_value', 9: 'string_array_value'}
_SCALARS: dict[int, type] = {1: bool, 2: int, 3: float, 4: str, 5: int, 6: bool, 7: int, 8: float, 9: str}


@dataclass(frozen=True)
class ParameterUpdate:
    """One parameter of one recorded ParameterEvent."""

    time_s: float
    """Bag time [s]: the session time the event arrived in."""
    node: str
    """The node's fully qualified name, as the event gives it ('/arc_node')."""
    name: str
    kind: Kind
    value: Value | None
    """The value set (None for a deleted parameter or one without a value)."""


def value_of(parameter_value: Any) -> Value | None:
    """The Python value of a deserialized rcl_interfaces/ParameterValue (None: not set)."""
    field = _FIELDS.get(int(parameter_value.type))
    if field is None:
        return None
    cast = _SCALARS[int(parameter_value.type)]
    raw = getattr(parameter_value, field)
    if int(parameter_value.type) <= 4:
        return cast(raw)
    return tuple(cast(x) for x in raw)


def updates(events: Sequence[Any], bag_times_ns: Sequence[int]) -> list[ParameterUpdate]:
    """Every parameter of the deserialized ParameterEvents ``events``, recorded at ``bag_times_ns``."""
    out: list[ParameterUpdate] = []
    for event, ns in sorted(zip(events, bag_times_ns, strict=True), key=lambda pair: pair[1]):
        kinds: tuple[tuple[Kind, Sequence[Any]], ...] = (
            ('declared', event.new_parameters), ('changed', event.changed_parameters),
            ('deleted', event.deleted_parameters))
        for kind, parameters in kinds:
            for p in parameters:
                value = None if kind == 'deleted' else value_of(p.value)
                out.append(ParameterUpdate(ns / 1e9, str(event.node), str(p.name), kind, value))
    return out

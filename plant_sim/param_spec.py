"""Typed, validated parameter dataclasses: one source of defaults, ranges, units and docs.

Every parameter of the plant and of the controllers is declared once with :func:`param`.
The same metadata validates a dataclass (:func:`validate`), reads scenario or YAML overrides
(:func:`with_overrides`) and, in the nodes, generates ROS parameter descriptors.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
from collections.abc import Mapping
from typing import Any, TypeVar

T = TypeVar('T')


class ParameterError(ValueError):
    """A parameter value a user supplied is unknown, of the wrong type or out of range."""


def param(default: Any, *, unit: str, doc: str, lo: float | None = None, hi: float | None = None,
          lo_open: bool = False) -> Any:
    """Declare a dataclass field with its unit, description and allowed range [lo, hi]."""
    meta = {'unit': unit, 'doc': doc, 'lo': lo, 'hi': hi, 'lo_open': lo_open}
    return dataclasses.field(default=default, metadata=meta)


def describe(cls: type, name: str) -> dict[str, Any]:
    """The metadata of one field: unit, doc, lo, hi, lo_open."""
    for f in dataclasses.fields(cls):
        if f.name == name:
            return dict(f.metadata)
    msg = f'{cls.__name__} has no parameter {name!r}'
    raise KeyError(msg)


def _as_float(value: float) -> float:
    """``value`` as a float; an integer beyond the largest float is infinite."""
    try:
        return float(value)
    except OverflowError:
        return math.inf if value > 0 else -math.inf


def check_value(cls: type, name: str, value: Any, source: str = '') -> Any:
    """Return ``value`` converted to the field's type, or raise ParameterError naming it."""
    where = f'{source}: ' if source else ''
    fields = {f.name: f for f in dataclasses.fields(cls)}
    if name not in fields:
        near = difflib.get_close_matches(name, sorted(fields), n=3, cutoff=0.6)
        nearest = f' (nearest: {", ".join(near)})' if near else ''
        known = ', '.join(sorted(fields))
        msg = f'{where}unknown parameter {name!r} for {cls.__name__}{nearest}; known: {known}.'
        raise ParameterError(msg)
    field = fields[name]
    default = field.default
    meta = field.metadata
    if isinstance(default, bool):
        if not isinstance(value, bool):
            msg = f'{where}{name} must be true or false, not {value!r}.'
            raise ParameterError(msg)
        return value
    if isinstance(default, int) and not isinstance(default, bool):
        if isinstance(value, bool) or not isinstance(value, int):
            msg = f'{where}{name} must be an integer, not {value!r}.'
            raise ParameterError(msg)
        number: float = value
    elif isinstance(default, str):
        if not isinstance(value, str):
            msg = f'{where}{name} must be a string, not {value!r}.'
            raise ParameterError(msg)
        return value
    else:
        if default is None and value is None:
            return None
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            msg = f'{where}{name} must be a number in {meta.get("unit", "")}, not {value!r}.'
            raise ParameterError(msg)
        number = _as_float(value)
    if not math.isfinite(_as_float(number)):
        msg = f'{where}{name} must be finite, not {value!r}.'
        raise ParameterError(msg)
    lo, hi = meta.get('lo'), meta.get('hi')
    unit = meta.get('unit', '')
    if lo is not None and (number < lo or (meta.get('lo_open') and number <= lo)):
        bound = '>' if meta.get('lo_open') else '>='
        msg = f'{where}{name} = {number:g} {unit} is impossible: it must be {bound} {lo:g} ({meta["doc"]}).'
        raise ParameterError(msg)
    if hi is not None and number > hi:
        msg = f'{where}{name} = {number:g} {unit} is impossible: it must be <= {hi:g} ({meta["doc"]}).'
        raise ParameterError(msg)
    return number if not isinstance(default, int) or isinstance(default, bool) else int(number)


def validate(obj: Any, source: str = '') -> None:
    """Check every field of a parameter dataclass; raise ParameterError naming the first bad one."""
    for f in dataclasses.fields(obj):
        check_value(type(obj), f.name, getattr(obj, f.name), source)


def with_overrides(obj: T, overrides: Mapping[str, Any] | None, source: str = '') -> T:
    """A copy of ``obj`` with ``overrides`` applied and validated; unknown keys are errors."""
    if not overrides:
        validate(obj, source)
        return obj
    cls = type(obj)
    values = {k: check_value(cls, k, v, source) for k, v in overrides.items()}
    new = dataclasses.replace(obj, **values)  # type: ignore[type-var]
    validate(new, source)
    return new

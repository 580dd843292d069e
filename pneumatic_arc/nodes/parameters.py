"""Parameters generated from the core's dataclasses, and plain ones, declared with descriptors.

Every field of a parameter dataclass becomes a ROS parameter with a descriptor (description with
the unit, range, read-only where asked). A set request is validated by building the new dataclass
(:func:`plant_sim.param_spec.with_overrides`); a bad value is refused with that error as the
reason, and an accepted one reaches the core from the next step. A value given at start-up that
the declaration refuses is one sentence (a ValueError: exit 2), and so is a parameter given that no
node of the process declares (:func:`check_declared`, the rule of :mod:`pneumatic_arc.undeclared`)
or a required one not given (:func:`declare_required`).
"""

from __future__ import annotations

import dataclasses
import difflib
from collections.abc import Callable, Sequence
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter

from plant_sim.param_spec import ParameterError, with_overrides
from pneumatic_arc.nodes.rclpy_compat import parameter_overrides
from pneumatic_arc.undeclared import SWITCH, NodeNames, find, sentence


def _descriptor(field: dataclasses.Field[Any], read_only: bool) -> ParameterDescriptor:
    meta = field.metadata
    unit = meta.get('unit', '')
    desc = ParameterDescriptor(description=f"{meta.get('doc', '')} [{unit}]" if unit else meta.get('doc', ''),
                               read_only=read_only)
    lo, hi = meta.get('lo'), meta.get('hi')
    if isinstance(field.default, (bool, str)):
        return desc
    if lo is not None and hi is not None:
        if isinstance(field.default, int):
            desc.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
        else:
            desc.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]
    return desc


class DataclassParameters:
    """Declares a dataclass's fields as parameters of ``node`` and keeps the validated value."""

    def __init__(self, node: Node, initial: Any, *, read_only: Sequence[str] = (),
                 on_change: Callable[[Any], None] | None = None) -> None:
        self.node = node
        self.value = initial
        self._on_change = on_change
        values = {}
        for f in dataclasses.fields(initial):
            declared = declare_checked(node, f.name, getattr(initial, f.name), _descriptor(f, f.name in read_only))
            values[f.name] = declared.value
        try:
            self.value = with_overrides(initial, values, node.get_name())
        except ParameterError as exc:  # one sentence, exit 2
            raise ParameterError(self._named(exc)) from None
        self._pending = self.value
        node.add_on_set_parameters_callback(self._validate)
        node.add_post_set_parameters_callback(self._apply)

    def _validate(self, params: list[Parameter]) -> SetParametersResult:
        names = {f.name for f in dataclasses.fields(self.value)}
        changes = {p.name: p.value for p in params if p.name in names}
        if not changes:
            return SetParametersResult(successful=True)
        try:
            self._pending = with_overrides(self.value, changes, self.node.get_name())
        except ParameterError as exc:
            return SetParametersResult(successful=False, reason=self._named(exc))
        return SetParametersResult(successful=True)

    def _named(self, exc: ParameterError) -> str:
        """The rule's sentence naming the node, whichever rule refused the value (a field's or the
        dataclass's, which names its class)."""
        name = self.node.get_name()
        text = str(exc).removeprefix(f'{type(self.value).__name__}: ')
        return text if text.startswith(f'{name}: ') else f'{name}: {text}'

    def _apply(self, params: list[Parameter]) -> None:
        names = {f.name for f in dataclasses.fields(self.value)}
        if not any(p.name in names for p in params):
            return
        self.value = self._pending
        if self._on_change is not None:
            self._on_change(self.value)


def declare(node: Node, name: str, default: Any, description: str, *, read_only: bool = True) -> Any:
    """Declare one plain parameter and return its value."""
    return declare_checked(node, name, default, ParameterDescriptor(description=description,
                                                                    read_only=read_only)).value


def declare_checked(node: Node, name: str, default: Any, descriptor: ParameterDescriptor) -> Parameter:
    """``node.declare_parameter``, with a value of the wrong type or out of the descriptor's range
    given at start-up (``-p name:=value``) turned into one sentence (a ValueError, exit 2)."""
    from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException

    given = parameter_overrides(node).get(name)  # what -p or a parameter file said, before it is refused
    value = f' = {given.value!r}' if given is not None else ''
    try:
        return node.declare_parameter(name, default, descriptor)
    except InvalidParameterTypeException:
        hint = ' (write 5.0, not 5, for a float)' if isinstance(default, float) else ''
        if isinstance(default, str) and given is not None:
            hint = f' (a number or a boolean is read as one: quote it, {name}:="\'{given.value}\'")'
        msg = (f'{node.get_name()}: parameter {name}{value} must be a {type(default).__name__} like the default '
               f'{default!r}{hint}.')
        raise ValueError(msg) from None
    except InvalidParameterValueException as exc:
        ranges = list(descriptor.floating_point_range) + list(descriptor.integer_range)
        allowed = f'it must be within {ranges[0].from_value:g}..{ranges[0].to_value:g}' if ranges else str(exc)
        about = f' ({descriptor.description})' if descriptor.description else ''
        msg = f'{node.get_name()}: parameter {name}{value} is refused: {allowed}{about}.'
        raise ValueError(msg) from None




def declare_required(node: Node, name: str, description: str, *, example: str) -> str:
    """Declare a string parameter the node cannot run without; not given (or empty), one sentence
    naming it, and a given name close to it if there is one (a misspelling)."""
    value = str(declare(node, name, '', description))
    if not value:
        strays = [given for given in parameter_overrides(node) if not node.has_parameter(given)]
        near = difflib.get_close_matches(name, strays, n=1, cutoff=0.6)
        hint = f' ({near[0]} was given: is it {name} misspelt?)' if near else ''
        msg = f'{node.get_name()}: no {name} given{hint}; start it with -p {name}:={example} ({description}).'
        raise ValueError(msg)
    return value


def names_of(node: Node) -> NodeNames:
    """What ``node`` was given at start-up and what it has declared, for :func:`check_declared`."""
    declared = frozenset(node.list_parameters([], 0).names)
    ignores = bool(node.get_parameter(SWITCH).value) if SWITCH in declared else False
    return NodeNames(node.get_name(), frozenset(parameter_overrides(node)), declared, ignores)


def check_declared(names: Sequence[NodeNames], process: str, logger: Any) -> None:
    """Refuse, in one sentence (a ValueError: exit 2), the parameters the process's nodes were given
    and do not declare (:mod:`pneumatic_arc.undeclared`); the ones the nodes' switch lets through
    are each logged as a warning on ``logger``. Call once every node has declared its parameters and
    before any of them starts (opens its rig, its bag)."""
    found = find(names)
    refused = [u for u in found if not u.ignored]
    if refused:
        raise ValueError(sentence(refused, process, alone=len(names) == 1))
    for u in found:
        verb = 'does' if len(u.nodes) == 1 else 'do'
        who = f'no node of {process} declares' if u.everywhere else f'{", ".join(u.nodes)} {verb} not declare'
        logger.warning(f'ignoring the parameter {u.name}, which {who} ({SWITCH} is true)')

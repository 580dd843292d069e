"""The bridge's rig backends, as plug-ins: Python entry points of the group ``pneumatic_arc.rig_backends``.

A package registers a backend by naming its class (a subclass of
:class:`~pneumatic_arc.rig.bridge.backend.Backend`) under an entry-point name, which is what
``backend:=NAME`` selects; ``sim`` and ``udp`` are registered the same way, by this project's
setup.py. ``pneumatic-arc rig-check --backends`` lists what is installed. docs/rig_backends.md shows
how, with a DAQ-card skeleton.
"""

from __future__ import annotations

import functools
from importlib.metadata import EntryPoint, entry_points

from pneumatic_arc.rig.bridge.backend import Backend

GROUP = 'pneumatic_arc.rig_backends'


class BackendError(ValueError):
    """A backend that is not installed or does not load (the message names it and says what to do)."""


@functools.cache
def backends() -> dict[str, EntryPoint]:
    """Every installed backend by name (an entry point of :data:`GROUP`)."""
    return {entry.name: entry for entry in entry_points(group=GROUP)}


def names() -> tuple[str, ...]:
    return tuple(sorted(backends()))


def choices() -> str:
    """The installed names, as a sentence lists them: 'a', 'b' or 'c'."""
    quoted = [repr(name) for name in names()]
    if not quoted:
        return 'one of the installed backends (none is: run make setup, which registers sim and udp)'
    return quoted[0] if len(quoted) == 1 else f"{', '.join(quoted[:-1])} or {quoted[-1]}"


def load(name: str) -> type[Backend]:
    """The backend class registered as ``name``; a :class:`BackendError` naming it if it is none."""
    entry = backends().get(name)
    if entry is None:
        msg = f'plant_node: backend must be {choices()}, not {name!r}.'
        raise BackendError(msg)
    try:
        cls = entry.load()
    except Exception as exc:  # a user's package: whatever it raises on import is theirs, said in one sentence
        msg = f'plant_node: the rig backend {name!r} ({entry.value}) does not load: {type(exc).__name__}: {exc}.'
        raise BackendError(msg) from None
    if not (isinstance(cls, type) and issubclass(cls, Backend)):
        msg = (f'plant_node: the rig backend {name!r} ({entry.value}) is not a subclass of '
               'pneumatic_arc.rig.bridge.backend.Backend.')
        raise BackendError(msg)
    return cls

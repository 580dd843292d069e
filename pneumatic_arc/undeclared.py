"""Parameters a node process was given that no node of it declares: refused at start-up.

ROS hands a node every parameter meant for it (``-p name:=value`` and a parameter file's ``/**``
section reach every node of the process, a ``<node>:`` section and ``-p <node>:name:=value`` only
that node), and rclpy quietly drops the ones the node never declares: a misspelt name runs the
default in its place. Here, once the nodes of a process have declared their parameters:

- a name given to *every* node of the process (a global ``-p``, a ``/**`` section; in
  ``composed_session`` every node's parameters come so) must be declared by at least one of them;
- a name given to *some* nodes (a node's own section) must be declared by each node it reaches.

A process of one node is the same rule with one node. A node whose ``ignore_undeclared_parameters``
is true lets its names through, each logged as ignored. ROS-free: the nodes hand over names
(:func:`pneumatic_arc.nodes.parameters.check_declared`).
"""

from __future__ import annotations

import difflib
from collections.abc import Sequence
from dataclasses import dataclass

SWITCH = 'ignore_undeclared_parameters'
"""Every node's read-only parameter: true starts the node with parameters it does not declare (ignored)."""


@dataclass(frozen=True)
class NodeNames:
    """What one node of the process was given and what it declares."""

    node: str
    given: frozenset[str]
    declared: frozenset[str]
    ignores: bool = False
    """The node's :data:`SWITCH`."""


@dataclass(frozen=True)
class Undeclared:
    """One name given and declared by no node that should: :attr:`nodes` are the ones it reached."""

    name: str
    nodes: tuple[str, ...]
    everywhere: bool
    """Given to every node of a process of several (a global argument): no node declares it."""
    nearest: tuple[str, ...]
    ignored: bool
    """Every node it reached ignores undeclared parameters: a warning, not an error."""


def find(nodes: Sequence[NodeNames]) -> list[Undeclared]:
    """The undeclared names of a process's ``nodes`` (module docstring), in the order first given."""
    declared_anywhere = frozenset().union(*(n.declared for n in nodes))
    names = list(dict.fromkeys(name for n in nodes for name in sorted(n.given)))
    found = []
    for name in names:
        reached = [n for n in nodes if name in n.given]
        everywhere = len(reached) == len(nodes) > 1
        if everywhere:
            missing = reached if name not in declared_anywhere else []
            candidates = declared_anywhere
        else:
            missing = [n for n in reached if name not in n.declared]
            candidates = frozenset().union(*(n.declared for n in missing))
        if missing:
            nearest = difflib.get_close_matches(name, sorted(candidates), n=3, cutoff=0.6)
            found.append(Undeclared(name, tuple(n.node for n in missing), everywhere, tuple(nearest),
                                    all(n.ignores for n in missing)))
    return found


def _clause(u: Undeclared, process: str, alone: bool) -> str:
    near = f'nearest: {", ".join(u.nearest)}' if u.nearest else 'no declared name is near it'
    if alone:
        return f'{u.name} ({near})'
    if u.everywhere:
        return f'{u.name} ({near}) is a parameter of no node of {process}'
    return (f'{u.name} ({near}), given to {", ".join(u.nodes)}, is not a parameter of '
            f'{"it" if len(u.nodes) == 1 else "them"}')


def sentence(found: Sequence[Undeclared], process: str, *, alone: bool) -> str:
    """One sentence for the refused names (``alone``: a process of one node, ``process`` its name)."""
    clauses = [_clause(u, process, alone) for u in found]
    many = len(clauses) > 1
    if alone:
        listed = clauses[0] if not many else ', '.join(clauses[:-1]) + ' and ' + clauses[-1]
        said = f'{listed} {"are not parameters" if many else "is not a parameter"} of {process}'
    else:
        said = '; '.join(clauses)
    them = 'the names or leave them' if many else 'the name or leave it'
    return (f'{process}: {said}; correct {them} out (or start with -p {SWITCH}:=true to run without '
            f'{"them" if many else "it"}).')

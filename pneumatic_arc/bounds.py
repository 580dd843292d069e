"""Files a user hands over, read within bounds: a size limit on every file, a nesting limit on YAML.

Every reader of a user's scenario, parameter file, model file or table goes through here, so a
wrong path (``/dev/zero``, a log file, a generated YAML bomb) is one sentence naming the file and
the bound it hit, before it fills the memory or overflows Python's stack. The bounds are far above
what the project's own files need (docs/reference/bounds.md):

- a table (CSV) at most :data:`MAX_TABLE_BYTES`: a reference or motion table is interpolated
  linearly between its rows, so a long run needs no more rows than its trajectory has corners;
- a YAML file at most :data:`MAX_YAML_BYTES` and :data:`MAX_YAML_DEPTH` levels of nesting (a
  scenario has three, a ROS parameter file four); ruamel.yaml builds a document by recursion,
  one Python frame or more per level, so a deep one is refused from its tokens before it is built.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from ruamel.yaml import YAML
from ruamel.yaml.error import YAMLError
from ruamel.yaml.tokens import (
    BlockEndToken,
    BlockMappingStartToken,
    BlockSequenceStartToken,
    FlowMappingEndToken,
    FlowMappingStartToken,
    FlowSequenceEndToken,
    FlowSequenceStartToken,
)

MAX_TABLE_BYTES = 64 * 2**20
"""Largest CSV table read (a reference, a motion, a measured sweep): 64 MiB, some 3 million rows."""
MAX_YAML_BYTES = 2**20
"""Largest YAML file read (scenario, parameter file, area map, flow model): 1 MiB."""
MAX_YAML_DEPTH = 32
"""Deepest nesting of mappings and sequences read from YAML."""

_OPEN = (BlockMappingStartToken, BlockSequenceStartToken, FlowMappingStartToken, FlowSequenceStartToken)
_CLOSE = (BlockEndToken, FlowMappingEndToken, FlowSequenceEndToken)


class InputBoundError(ValueError):
    """A file a user supplied is beyond a bound; the message names the file and the bound."""


def format_bytes(count: float) -> str:
    """``count`` bytes for a reader: '512 B', '64 MiB', '2.26 TiB'."""
    for unit, size in (('TiB', 2**40), ('GiB', 2**30), ('MiB', 2**20), ('KiB', 2**10)):
        if count >= size:
            return f'{count / size:.3g} {unit}'
    return f'{count:.0f} B'


def read_text(path: Path, limit_bytes: int, what: str, *, advice: str = '') -> str:
    """The text of ``path`` if it holds at most ``limit_bytes``; never reads more than one byte past it.

    OSError and UnicodeDecodeError are the caller's to word; a file past the limit is an
    :class:`InputBoundError` naming ``what`` the file is (``'a table'``) and ending in ``advice``.
    """
    with path.open('rb') as stream:
        data = stream.read(limit_bytes + 1)
        if len(data) > limit_bytes:
            size = path.stat().st_size if path.is_file() else 0
            held = f' (it holds {format_bytes(size)})' if size else ''
            msg = f'{path}: larger than the {format_bytes(limit_bytes)} {what} may be{held}{advice}.'
            raise InputBoundError(msg)
    return data.decode('utf-8')


def nesting_depth(text: str, *, stop_above: int) -> int:
    """How deep mappings and sequences nest in the YAML ``text`` (0 for a scalar), from its tokens
    alone (no recursion); stops counting once the depth passes ``stop_above``. YAMLError for text
    that is not YAML."""
    depth = deepest = 0
    for token in YAML(typ='safe', pure=True).scan(text):
        if isinstance(token, _OPEN):
            depth += 1
            deepest = max(deepest, depth)
            if deepest > stop_above:
                break
        elif isinstance(token, _CLOSE):
            depth -= 1
    return deepest


def load_yaml(text: str, where: Path | str) -> Any:
    """The YAML 1.2 document ``text`` (safe types only) if it keeps within :data:`MAX_YAML_BYTES` and
    :data:`MAX_YAML_DEPTH`, else an :class:`InputBoundError` naming ``where`` it came from. YAMLError
    for text that is not YAML, and for a scalar no Python value holds (an integer of more than 4300
    digits, the 13th month of a timestamp), which ruamel.yaml raises as ValueError."""
    size = len(text.encode('utf-8', 'surrogatepass'))
    if size > MAX_YAML_BYTES:
        msg = f'{where}: larger than the {format_bytes(MAX_YAML_BYTES)} a YAML file may be (it holds ' \
              f'{format_bytes(size)}).'
        raise InputBoundError(msg)
    if nesting_depth(text, stop_above=MAX_YAML_DEPTH) > MAX_YAML_DEPTH:
        msg = f'{where}: nested deeper than the {MAX_YAML_DEPTH} levels of mappings and sequences a YAML file may have.'
        raise InputBoundError(msg)
    try:
        return YAML(typ='safe', pure=True).load(text)
    except (ValueError, OverflowError) as exc:
        raise YAMLError(f'a value no Python type holds ({exc})') from None


def read_yaml(path: Path, what: str) -> Any:
    """:func:`load_yaml` of the file ``path`` (read with :func:`read_text` up to :data:`MAX_YAML_BYTES`)."""
    return load_yaml(read_text(path, MAX_YAML_BYTES, what), path)

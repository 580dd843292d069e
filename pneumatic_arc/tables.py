"""Named columns to and from CSV files with a header line: the one writer and reader of every table."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np

from pneumatic_arc.bounds import MAX_TABLE_BYTES, InputBoundError, read_text


def write_columns_csv(path: Path, columns: Mapping[str, np.ndarray]) -> None:
    """One column per entry, the names as the header, 9 significant digits."""
    names = list(columns)
    table = np.column_stack([columns[n] for n in names])
    np.savetxt(path, table, delimiter=',', header=','.join(names), comments='', fmt='%.9g')


class TableError(ValueError):
    """A CSV table a user supplied is unusable; the message names the file and, where it can, the line."""


def read_columns_csv(path: Path, names: tuple[str, ...], *, row_hint: str,
                     row_ok: Callable[[list[float]], bool] | None = None) -> np.ndarray:
    """The rows of a table whose header starts with ``names``, as floats (one row per line).

    Every value must be finite and, if given, pass ``row_ok``; otherwise the error names the line
    and says what was expected (``row_hint``). Further columns are ignored. A file larger than
    :data:`~pneumatic_arc.bounds.MAX_TABLE_BYTES` is refused before it is read.
    """
    try:
        lines = read_text(path, MAX_TABLE_BYTES, 'a table',
                          advice=': thin it out, the rows are interpolated linearly').strip().splitlines()
    except InputBoundError as exc:
        raise TableError(str(exc)) from None
    except (OSError, UnicodeDecodeError) as exc:
        msg = f'{path}: cannot read it ({exc}).'
        raise TableError(msg) from None
    if not lines or [h.strip() for h in lines[0].split(',')][:len(names)] != list(names):
        msg = f'{path}: the first line must be the header "{",".join(names)}".'
        raise TableError(msg)
    rows = []
    for number, line in enumerate(lines[1:], start=2):
        try:
            values = [float(c) for c in line.split(',')[:len(names)]]
        except ValueError:
            values = []
        if len(values) != len(names) or not all(np.isfinite(values)) or (row_ok is not None and not row_ok(values)):
            msg = f'{path}, line {number}: expected {row_hint}, got "{line.strip()}".'
            raise TableError(msg)
        rows.append(values)
    return np.array(rows).reshape(-1, len(names))

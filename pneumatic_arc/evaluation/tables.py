"""Named columns to a CSV file with a header line: the one writer of every time-series table."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np


def write_columns_csv(path: Path, columns: Mapping[str, np.ndarray]) -> None:
    """One column per entry, the names as the header, 9 significant digits."""
    names = list(columns)
    table = np.column_stack([columns[n] for n in names])
    np.savetxt(path, table, delimiter=',', header=','.join(names), comments='', fmt='%.9g')

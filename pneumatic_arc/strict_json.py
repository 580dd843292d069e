"""Strict JSON out: a number that is not finite is written as null, never as NaN or Infinity.

Python's ``json`` writes ``NaN`` and ``Infinity`` by default, which RFC 8259 parsers (jq, a browser,
Go, Rust's serde) reject. Everything the package prints or stores as JSON goes through :func:`dumps`.
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np


def finite(value: Any) -> Any:
    """``value`` with every non-finite float (NumPy's too) replaced by None, containers walked."""
    if isinstance(value, dict):
        return {k: finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [finite(v) for v in value]
    if isinstance(value, np.ndarray):
        return finite(value.tolist())
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


def dumps(value: Any, **kwargs: Any) -> str:
    """``json.dumps`` of :func:`finite` ``(value)``; raises if a non-finite number still got through."""
    return json.dumps(finite(value), allow_nan=False, **kwargs)


def loads(text: str) -> Any:
    """Parse as a strict parser does: ``NaN``, ``Infinity`` and ``-Infinity`` are errors (ValueError)."""
    def refuse(token: str) -> Any:
        msg = f'{token} is not JSON (RFC 8259 has no non-finite numbers)'
        raise ValueError(msg)
    return json.loads(text, parse_constant=refuse)

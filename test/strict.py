"""A strict JSON reader for the tests, independent of the package: RFC 8259 has no NaN or Infinity."""

from __future__ import annotations

import json
from typing import Any


def _refuse(token: str) -> Any:
    msg = f'{token} in JSON output: a strict parser (jq, a browser, serde) rejects it'
    raise AssertionError(msg)


def loads(text: str) -> Any:
    """``json.loads`` that fails the test on ``NaN``, ``Infinity`` or ``-Infinity``."""
    return json.loads(text, parse_constant=_refuse)

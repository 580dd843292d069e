"""Progress of long runs (tuning, sweeps): a tqdm bar on a terminal, plain lines when the output is not one."""

from __future__ import annotations

import sys
from typing import Any, TextIO


class Progress:
    """``total`` steps; :meth:`step` with the line a log would get and the bar's postfix."""

    def __init__(self, total: int, label: str, *, stream: TextIO | None = None, every: int = 1) -> None:
        self.stream = stream if stream is not None else sys.stdout
        self.total = total
        self.every = max(1, every)
        """Off a terminal, a line every this many steps (and at the last)."""
        self.bar: Any = None
        if self.stream.isatty():
            from tqdm import tqdm

            self.bar = tqdm(total=total, desc=label, unit='trial', file=sys.stderr, dynamic_ncols=True)

    def step(self, done: int, line: str, postfix: dict[str, str]) -> None:
        """``done`` steps finished: the bar moves (rate and time left), or ``line`` is printed."""
        if self.bar is None:
            if done % self.every == 0 or done == self.total:
                print(line, file=self.stream, flush=True)
            return
        self.bar.set_postfix(postfix, refresh=False)
        self.bar.update(done - self.bar.n)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()

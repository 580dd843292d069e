"""The last step of `make setup`: compile the kernels once into numba's cache.

Run once for the installed copy (what the nodes and `pneumatic-arc` import) and once for the
checkout (what the tests import): numba keeps a cache per source file path. Both loops run (the
compiled one, and the interpreted one, which calls each class's compiled step as the nodes do),
for both controllers, over 10 ms. With the cache warm it takes a second or two.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path


def main() -> None:
    import pneumatic_arc
    from pneumatic_arc.experiment import runner, scenario

    root = Path(__file__).resolve().parents[1]
    short = dataclasses.replace(scenario.load(root / 'config' / 'scenarios' / 'sine_moving.yaml'), duration_s=0.01)
    started = time.perf_counter()
    for kind in ('arc', 'pid'):
        for compiled in (True, False):
            runner.run(short, kind, compiled=compiled)
    print(f'setup: compiled kernels of {Path(pneumatic_arc.__file__).parent} cached '
          f'({time.perf_counter() - started:.1f} s)')


if __name__ == '__main__':
    main()

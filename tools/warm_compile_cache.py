"""The last step of `make setup`: compile the kernels once into numba's cache.

Run once for the installed copy (what the nodes and `pneumatic-arc` import) and once for the
checkout (what the tests import): numba keeps a cache per source file path. Both loops run (the
compiled one, and the interpreted one, which calls each class's compiled step as the nodes do),
for every controller of valve B, over 10 ms; the interpreted one also with every closed-loop
controller of valve A; then ``simulate`` of every pair of controllers a user can run, on the
reference scenario of each kind of motion (an out-and-back for the open loop, moves and a sine for
the closed-loop ones), which compiles what those runs and their metrics need. With the cache warm it takes a second or
two. Caches of older sources beyond the newest few are removed (``plant_sim.compile_cache.prune``).
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import time
from pathlib import Path


def main() -> None:
    import os

    import pneumatic_arc
    from plant_sim import compile_cache
    from pneumatic_arc.cli.main import main as main_cli
    from pneumatic_arc.control import registry
    from pneumatic_arc.experiment import runner, scenario

    root = Path(__file__).resolve().parents[1]
    scenarios = root / 'config' / 'scenarios'
    short = dataclasses.replace(scenario.load(scenarios / 'sine_moving.yaml'), duration_s=0.01)
    started = time.perf_counter()
    for kind in registry.names('b'):
        for compiled in (True, False):
            runner.run(short, kind, compiled=compiled)
    motion = dataclasses.replace(scenario.load(scenarios / 'motion_sine.yaml'), duration_s=0.01)
    for kind in registry.names('a'):
        if registry.spec(kind, 'a').closed_loop_motion:
            runner.run(motion, 'arc', motion=kind, compiled=False)
    # every pair a user can run, as `simulate` runs it (the compiled loop, the metrics), on each kind of
    # position reference: what is compiled differs by pair and by reference
    for name in ('sine_moving', 'motion_points', 'motion_sine'):
        for valve_b in registry.names('b'):
            for valve_a in registry.names('a'):
                if registry.spec(valve_a, 'a').closed_loop_motion == (name != 'sine_moving'):
                    with contextlib.redirect_stdout(io.StringIO()):
                        main_cli(['simulate', str(scenarios / f'{name}.yaml'), '--controller', valve_b,
                                  '--motion', valve_a, '--json'])
    print(f'setup: compiled kernels of {Path(pneumatic_arc.__file__).parent} cached '
          f'({time.perf_counter() - started:.1f} s)')
    if not os.environ.get('NUMBA_CACHE_DIR'):
        current = compile_cache.default_directory()
        removed, freed = compile_cache.prune(current)
        if removed:
            print(f'setup: removed {removed} caches of older sources from {current.parent} ({freed / 2**20:.0f} MiB)')


if __name__ == '__main__':
    main()

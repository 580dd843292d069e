"""`python bench/footprint.py`: what a run holds per control period, beside the figures
:mod:`pneumatic_arc.experiment.footprint` refuses a scenario with (docs/reference/bounds.md).

Each figure is the growth between a short and a longer run of the same scenario (graph_support's
short step at 1 kHz), divided by the periods between them, so what every run holds whatever its
length (the compiled code, the area map) drops out:

- the in-process runner: tracemalloc's peak over ``runner.run`` (numpy traces its arrays), ARC and PID;
- a session (composed, lockstep): its bag's size on disk; ``bag.reader.read`` of it under
  tracemalloc (what ``experiment`` holds when it evaluates the bag); the recorder's
  :class:`~pneumatic_arc.bag.writer.BagWriter` writing the longer bag's messages again, under
  tracemalloc (the chunk index it keeps until it closes).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import tempfile
import tracemalloc
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'test'))

from graph_support import SHORT  # noqa: E402

from pneumatic_arc.bag import reader  # noqa: E402
from pneumatic_arc.bag.writer import BagWriter  # noqa: E402
from pneumatic_arc.experiment import footprint, runner, scenario, session  # noqa: E402


def traced_peak(work: Callable[[], object]) -> int:
    """tracemalloc's peak [B] while ``work`` runs."""
    tracemalloc.start()
    try:
        work()
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def per_period(short: tuple[int, float], long: tuple[int, float]) -> float:
    """Growth per period between (periods, bytes) of a short and a long run."""
    return (long[1] - short[1]) / (long[0] - short[0])


def runner_figures(sc: scenario.Scenario, durations: tuple[float, float]) -> None:
    runner.run(dataclasses.replace(sc, duration_s=0.05), 'arc')  # the compiled loop loaded
    for kind in ('arc', 'pid'):
        runs = [dataclasses.replace(sc, duration_s=d) for d in durations]
        points = [(r.steps, float(traced_peak(lambda r=r, k=kind: runner.run(r, k)))) for r in runs]  # type: ignore[misc]
        print(f'runner, {kind}: {per_period(*points):6.0f} B a period (figure {footprint.RUNNER_BYTES_PER_PERIOD})')


def session_figures(folder: Path, durations: tuple[float, float]) -> None:
    bags = []
    for d in durations:
        path = folder / f'short_{d:g}.yaml'
        path.write_text(SHORT.replace('duration: 1.2', f'duration: {d}'))
        sc = scenario.load(path)
        bag = folder / f'bag_{d:g}'
        session.run_session(sc, 'arc', bag, compose=True, quiet=True)
        bags.append((sc.steps, bag))
    disk = [(n, float(sum(f.stat().st_size for f in bag.iterdir()))) for n, bag in bags]
    print(f'bag on disk: {per_period(*disk):6.0f} B a period (figure {footprint.BAG_BYTES_PER_PERIOD})')
    reader.read(bags[0][1])
    read = [(n, float(traced_peak(lambda bag=bag: reader.read(bag)))) for n, bag in bags]  # type: ignore[misc]
    print(f'reading the bag: {per_period(*read):6.0f} B a period (figure {footprint.BAG_READ_BYTES_PER_PERIOD})')
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    with AnyReader([bags[1][1]], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as bag_reader:
        messages = [(c.topic, t, bytes(raw)) for c, t, raw in bag_reader.messages()]
    held = []
    for copies in (1, 4):  # the longer bag's messages written once, then four times over
        tracemalloc.start()
        writer = BagWriter(folder / f'rewritten_{copies}', {})
        start = tracemalloc.get_traced_memory()[0]
        for k in range(copies):
            for topic, stamp, raw in messages:
                writer.write(topic, stamp + k * 10**12, raw)
        held.append((copies * bags[1][0], float(tracemalloc.get_traced_memory()[0] - start)))
        tracemalloc.stop()
        writer.close()
    print(f'the recorder\'s index: {per_period(*held):6.1f} B a period (figure {footprint.RECORDER_BYTES_PER_PERIOD})')


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--no-session', action='store_true', help='only the in-process runner (no nodes started)')
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / 'short.yaml'
        path.write_text(SHORT)
        runner_figures(scenario.load(path), (3.0, 9.0))
        if not args.no_session:
            session_figures(Path(tmp), (1.2, 6.0))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())

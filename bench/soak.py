"""`make soak`: a long real-time session (default 10 min, ARC, a process per node) with the memory of every node.

Prints each node's resident memory at the start and the end and its growth, the share of periods
without a fresh command, and the share of periods the controller never answered, minute by minute
(a build-up of missed messages would show as that share growing). ``--minutes`` and ``--compose`` change it.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from pneumatic_arc.bag import reader
from pneumatic_arc.experiment import scenario, session

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--minutes', type=float, default=10.0)
    parser.add_argument('--compose', action='store_true', help='all nodes in one process instead of one each')
    args = parser.parse_args()
    out = Path(tempfile.mkdtemp(prefix='pneumatic_arc_soak_'))
    text = (ROOT / 'config' / 'scenarios' / 'sine_moving.yaml').read_text()
    path = out / 'soak.yaml'
    path.write_text(text.replace('duration: 10.0', f'duration: {60.0 * args.minutes}'))
    sc = scenario.load(path)
    print(f'soak: {args.minutes:g} min in real time at 1 kHz, ARC, '
          f'{"a process per node" if not args.compose else "one process"}, bag in {out}', flush=True)
    r = session.run_session(sc, 'arc', out / 'bag', mode='realtime', compose=args.compose, quiet=True,
                            timeout_s=120.0 * args.minutes + 120.0)
    s = r.stats
    steps = max(1, int(s.get('steps', 1)))
    print(f'periods without a fresh command: {s.get("missing_commands")} of {steps} '
          f'({100.0 * float(s.get("missing_commands", 0)) / steps:.2f} %), '
          f'loop at {s.get("real_time_factor", float("nan")):.2f}x of the wall clock, '
          f'latency p50 {s.get("latency_p50_ms", float("nan")):.2f} ms '
          f'p99 {s.get("latency_p99_ms", float("nan")):.2f} ms')
    for node, samples in s.get('memory_mb', {}).items():
        if len(samples) >= 2:
            (t0, m0), (t1, m1) = samples[1], samples[-1]  # the first sample is taken during start-up
            print(f'  {node:<18} {m0:7.1f} MiB at {t0:5.0f} s -> {m1:7.1f} MiB at {t1:5.0f} s '
                  f'({m1 - m0:+.1f} MiB, {60.0 * (m1 - m0) / max(t1 - t0, 1.0):+.2f} MiB/min)')
            # growth that levels off (a pool filling) and growth that does not (a leak) differ here
            marks = [next((m for t, m in samples if t >= 60.0 * k), samples[-1][1])
                     for k in range(1, int(samples[-1][0] // 60.0) + 1)]
            print(f'  {"":<18} each minute: ' + ' '.join(f'{m:.0f}' for m in marks) + ' MiB')
    rec = reader.read(r.bag)
    print(f'bag: {len(rec.data["time_s"])} periods recorded, partial: {rec.partial}')
    # a build-up of missed messages would show as a share of unanswered periods growing minute by minute
    unanswered = np.isnan(rec.data['u_b_v'])
    per_minute = [100.0 * float(np.mean(unanswered[i:i + 60_000])) for i in range(0, len(unanswered), 60_000)]
    print('periods without a controller answer in the bag, per minute [%]: '
          + ' '.join(f'{m:.1f}' for m in per_minute))


if __name__ == '__main__':
    main()

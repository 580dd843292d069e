"""`make firmware-aims`: the aims of firmware/README.md, on this machine, in one run.

Each part serves a composed real-time session of ``--seconds`` (ARC, ``experiment --mode realtime
--compose``) from a target at SCHED_FIFO ``--priority``, with ``bare-loop`` beside it at the same
priority from the session's first period for as long:

1. the C target (build/firmware/parc-target): the lateness of its ticks against its own 1 kHz
   deadlines (p50, p99, max) over the bare loop's, and its periods without a fresh command (N3);
2. the Python target (``pneumatic-arc rig-target``): its periods without a fresh command, under the
   same conditions.

The load (``/proc/loadavg``) is printed before each part; ``--repeat`` runs the pair again. Needs root
for SCHED_FIFO. About 4 min a pair at the default 60 s.
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import subprocess
import sys
import tempfile
import threading
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
BUILD = ROOT / 'build' / 'firmware'


def _load() -> str:
    return ' '.join(Path('/proc/loadavg').read_text().split()[:3])


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(('127.0.0.1', 0))
        port: int = s.getsockname()[1]
        return port


def _scenario(out: Path, seconds: float) -> Path:
    text = (ROOT / 'config' / 'scenarios' / 'sine_moving.yaml').read_text()
    path = out / 'aims.yaml'
    path.write_text(text.replace('duration: 10.0', f'duration: {seconds}'))
    return path


def _experiment(scenario: Path, port: int, bag: Path, seconds: float, priority: int) -> dict[str, Any]:
    args = [sys.executable, '-m', 'pneumatic_arc.cli', 'experiment', str(scenario), '--controller', 'arc',
            '--mode', 'realtime', '--compose', '--rig', f'udp://127.0.0.1:{port}', '--bag', str(bag), '--quiet',
            '--json']
    if priority > 0:
        args += ['--realtime-priority', str(priority), '--lock-memory']
    done = subprocess.run(args, cwd=ROOT, capture_output=True, text=True, timeout=seconds + 300)
    if done.returncode != 0:
        sys.exit(f'firmware_aims: the session failed: {done.stderr.strip()[-500:]}')
    result: dict[str, Any] = json.loads(done.stdout)
    return result


def _bare_loop_beside(seconds: float, priority: int, out: dict[str, Any], running: threading.Event) -> None:
    """Once the session runs, the bare loop for ``seconds`` at ``priority``; its figures into ``out``."""
    if not running.wait(timeout=300):
        return
    done = subprocess.run([str(BUILD / 'bare-loop'), '--seconds', str(int(seconds)), '--realtime-priority',
                           str(priority), '--json'], capture_output=True, text=True, timeout=seconds + 60)
    out.update(json.loads(done.stdout))


def _watch(target: subprocess.Popen[str], listening: threading.Event, running: threading.Event) -> None:
    """Reads the target's output: ``listening`` at its first line, ``running`` when a session runs (the
    C target says so; the Python target does not, and the session's start stands in for it)."""
    assert target.stdout is not None
    for line in target.stdout:
        listening.set()
        if ' running ' in line:
            running.set()
    listening.set()


def serve(name: str, command: list[str], out: Path, scenario: Path, seconds: float, priority: int,
          session_priority: int) -> dict[str, Any]:
    """One part: the target ``command`` (listening on a free port, its statistics to out/NAME.json), the
    session against it, and the bare loop beside them."""
    port = _free_port()
    stats = out / f'{name}.json'
    target = subprocess.Popen([*command, '--listen', f'127.0.0.1:{port}', '--realtime-priority', str(priority),
                               '--stats', str(stats)], cwd=ROOT, stdout=subprocess.PIPE, text=True)
    bare: dict[str, Any] = {}
    listening, running = threading.Event(), threading.Event()
    threading.Thread(target=_watch, args=(target, listening, running), daemon=True).start()
    beside = threading.Thread(target=_bare_loop_beside, args=(seconds, priority, bare, running))
    beside.start()
    try:
        listening.wait(timeout=120)
        if target.poll() is not None:
            sys.exit(f'firmware_aims: the {name} target did not start (exit {target.returncode}).')
        if name.startswith('python_target'):
            threading.Timer(8.0, running.set).start()   # about the composed session's start-up
        result = _experiment(scenario, port, out / f'bag_{name}', seconds, session_priority)
        (out / f'{name}_session.json').write_text(json.dumps(result, indent=1))
        running.set()
        target.wait(timeout=30)
    finally:
        if target.poll() is None:
            target.terminate()
        beside.join(timeout=seconds + 60)
    figures: dict[str, Any] = json.loads(stats.read_text())
    figures['bare'] = bare
    figures['bridge'] = result['timing']
    return figures


def _missed(figures: dict[str, Any]) -> str:
    periods = max(1, int(figures['periods']))
    latency = figures['bridge'].get('latency_p99_ms')
    return (f'{figures["missed_periods"]} of {periods} periods without a fresh command '
            f'({100.0 * figures["missed_periods"] / periods:.2f} %), {figures["watchdog_trips"]} watchdog trips, '
            f'{figures["overruns"]} overruns, round trip p50 {figures["latency_p50_ms"]:.2f} ms, p99 '
            f'{figures["latency_p99_ms"]:.2f} ms (the bridge: p99 '
            + ('n/a' if latency is None else f'{latency:.2f} ms') + ')')


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--seconds', type=float, default=60.0)
    parser.add_argument('--priority', type=int, default=80,
                        help='SCHED_FIFO priority of both targets and the bare loop')
    parser.add_argument('--session-priority', type=int, default=70,
                        help="SCHED_FIFO priority of the session's rig side and control chain (0: the default "
                             'scheduler)')
    parser.add_argument('--only', choices=('c', 'python'), help='one part only')
    parser.add_argument('--repeat', type=int, default=1, help='run the parts this many times')
    args = parser.parse_args()
    if os.geteuid() != 0:
        sys.exit('firmware_aims: SCHED_FIFO needs root; run it as root.')
    if not (BUILD / 'parc-target').exists():
        sys.exit('firmware_aims: no build/firmware/parc-target; run make firmware first.')
    out = Path(tempfile.mkdtemp(prefix='pneumatic_arc_firmware_aims_'))
    scenario = _scenario(out, args.seconds)
    session_at = args.session_priority or 'SCHED_OTHER'
    print(f'firmware aims: {args.seconds:g} s composed real-time sessions (ARC) at 1 kHz, targets and bare loop at '
          f'SCHED_FIFO {args.priority}, session at {session_at}; files in {out}', flush=True)
    for run in range(1, args.repeat + 1):
        if args.only in (None, 'c'):
            print(f'load before the C target: {_load()}', flush=True)
            command = [str(BUILD / 'parc-target'), '--mode', 'realtime']
            c = serve(f'c_target_{run}', command, out, scenario, args.seconds, args.priority, args.session_priority)
            bare = c['bare']
            print(f'C target: {_missed(c)}; tick lateness p50 {c["lateness_p50_us"]:.0f} us, p99 '
                  f'{c["lateness_p99_us"]:.0f} us, max {c["lateness_max_us"]:.0f} us over {c["ticks"]} ticks')
            print(f'  bare loop beside it: p50 {bare["lateness_p50_us"]:.0f} us, p99 {bare["lateness_p99_us"]:.0f} '
                  f'us, max {bare["lateness_max_us"]:.0f} us over {bare["wakeups"]} wake-ups; target / bare loop: '
                  f'p99 {c["lateness_p99_us"] / max(bare["lateness_p99_us"], 1.0):.2f}x, max '
                  f'{c["lateness_max_us"] / max(bare["lateness_max_us"], 1.0):.2f}x (aim: each at most 1.2x)',
                  flush=True)
        if args.only in (None, 'python'):
            print(f'load before the Python target: {_load()}', flush=True)
            command = [sys.executable, '-m', 'pneumatic_arc.cli', 'rig-target', str(scenario)]
            py = serve(f'python_target_{run}', command, out, scenario, args.seconds, args.priority,
                       args.session_priority)
            bare = py['bare']
            print(f'Python target: {_missed(py)}; bare loop beside it: p99 {bare.get("lateness_p99_us", 0):.0f} us, '
                  f'max {bare.get("lateness_max_us", 0):.0f} us', flush=True)
    print(f'load after: {_load()}')


if __name__ == '__main__':
    main()

"""However a session ends, its nodes end with it: each stop signal at a seeded random moment, lockstep
and real time, a process a node and composed. Asserted: no process of the session left within the
bound, the bag readable and marked partial, the bridge's last samples in the safe state, and the
session's exit status (128 + the signal; SIGKILL cannot be caught, the nodes' parent-death signal
stops them)."""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from graph_support import ROOT, SHORT, needs_install, start_cli, wait_for_progress

from pneumatic_arc.bag import reader as bag_reader
from pneumatic_arc.rig.bridge.params import BridgeParams
from pneumatic_arc.rig.link.protocol import STATUS_SAFE_STATE

pytestmark = [needs_install, pytest.mark.slow, pytest.mark.serial]
"""Every test here times a session's end against the wall clock: `make test` runs them alone."""

BOUND_S = 2.5
"""Every node gone this long after the signal: the session kills what is left at STOP_BOUND_S (2 s)."""


def _scenario(tmp_path: Path, duration_s: float = 3.0) -> Path:
    path = tmp_path / 'supervised.yaml'
    path.write_text(SHORT.replace('duration: 1.2', f'duration: {duration_s}').replace('end_s: 1.1', 'end_s: 2.8'))
    return path


def children_of(pid: int) -> list[int]:
    """The PIDs whose parent is ``pid`` (from /proc)."""
    found = []
    for stat in Path('/proc').glob('[0-9]*/stat'):
        try:
            fields = stat.read_text().rsplit(')', 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            found.append(int(stat.parent.name))
    return found


def alive(pids: list[int]) -> list[int]:
    """Those of ``pids`` still running (a zombie waiting for its parent counts as gone)."""
    running = []
    for pid in pids:
        try:
            state = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()[0]
        except OSError:
            continue
        if state != 'Z':
            running.append(pid)
    return running


def gone_within(pids: list[int], bound_s: float) -> float:
    """Seconds until every one of ``pids`` has ended; fails past ``bound_s``."""
    start = time.monotonic()
    while alive(pids):
        elapsed = time.monotonic() - start
        assert elapsed < bound_s, f'processes {alive(pids)} still running {elapsed:.2f} s after the signal'
        time.sleep(0.02)
    return time.monotonic() - start


def _stop_a_session(tmp_path: Path, sig: signal.Signals, mode: str, compose: bool, seed: int,
                    second_after_s: float | None = None) -> tuple[subprocess.Popen[str], Path, float, str]:
    """A session of the CLI, stopped by ``sig`` at a seeded random moment once it runs (and again
    ``second_after_s`` later); returns the CLI, its bag, the seconds its nodes took to end, and its stderr."""
    bag = tmp_path / 'bag'
    args = ['experiment', str(_scenario(tmp_path)), '--controller', 'arc', '--bag', str(bag), '--quiet',
            '--mode', mode, *(['--compose'] if compose else [])]
    cli = start_cli(args)
    try:
        wait_for_progress(bag, rows=200)
        time.sleep(random.Random(seed).uniform(0.0, 0.8))
        nodes = children_of(cli.pid)
        assert nodes, 'the session has no node processes'
        cli.send_signal(sig)
        if second_after_s is not None:
            time.sleep(second_after_s)
            cli.send_signal(sig)
        took = gone_within(nodes, BOUND_S)
        _, err = cli.communicate(timeout=120)
    finally:
        if cli.poll() is None:
            cli.kill()
            cli.wait()
    print(f'{sig.name} {mode} {"composed" if compose else "a process a node"}: nodes gone {took:.2f} s after it')
    return cli, bag, took, err


def _assert_partial_and_safe(bag: Path) -> None:
    rec = bag_reader.read(bag)
    assert rec.partial, 'a stopped session\'s bag must say partial'
    assert rec.custom_data.get('session_end') == 'stopped'
    samples = np.flatnonzero(np.isfinite(rec.data['p_b_measured_pa']))
    last = samples[-1]
    safe_v = BridgeParams().safe_voltage_v
    # the bridge's last sample reports both valves held at the safe voltage over the period before it
    assert rec.data['u_a_applied_v'][last] == pytest.approx(safe_v)
    assert rec.data['u_b_applied_v'][last] == pytest.approx(safe_v)
    assert int(rec.data['rig_status'][last]) & STATUS_SAFE_STATE


CAUGHT = [  # (signal, mode, composed): every stop signal, each mode and layout at least once; Ctrl-C twice
    (signal.SIGINT, 'lockstep', False),
    (signal.SIGTERM, 'realtime', True),
    (signal.SIGHUP, 'lockstep', True),
    (signal.SIGQUIT, 'realtime', False),
]


@pytest.mark.parametrize(('sig', 'mode', 'compose'), CAUGHT, ids=[f'{s.name}-{m}-{"composed" if c else "separate"}'
                                                                 for s, m, c in CAUGHT])
def test_a_stop_signal_ends_every_node_closes_the_bag_partial_and_leaves_the_valves_safe(
        tmp_path: Path, sig: signal.Signals, mode: str, compose: bool) -> None:
    # a second Ctrl-C 50 ms after the first (a user who hits it twice) must not cut the stop short
    again = 0.05 if sig == signal.SIGINT else None
    cli, bag, _, err = _stop_a_session(tmp_path, sig, mode, compose, seed=int(sig), second_after_s=again)
    assert cli.returncode == 128 + sig
    assert f'stopped by {sig.name}: every node stopped; the bag is kept at {bag} (partial)' in err  # none killed
    _assert_partial_and_safe(bag)


@pytest.mark.parametrize(('mode', 'compose'), [('lockstep', False), ('realtime', True)],
                         ids=['lockstep-separate', 'realtime-composed'])
def test_a_killed_session_still_stops_every_node_and_closes_the_bag(tmp_path: Path, mode: str, compose: bool) -> None:
    cli, bag, _, _ = _stop_a_session(tmp_path, signal.SIGKILL, mode, compose, seed=9 + int(compose))
    assert cli.returncode == -signal.SIGKILL
    _assert_partial_and_safe(bag)


def test_a_node_with_stop_with_parent_ends_when_its_launcher_is_killed(tmp_path: Path) -> None:
    """What ``ros2 launch`` of the session file relies on: the launcher (here a plain Python process
    that starts the bridge and waits) is SIGKILLed; the bridge, started with ``stop_with_parent``,
    stops by itself. Without the parameter it would run on, waiting for a graph."""
    from pneumatic_arc.experiment import session

    launcher_code = (
        'import subprocess, sys, time\n'
        'p = subprocess.Popen(sys.argv[1:])\n'
        'print(p.pid, flush=True)\n'
        'time.sleep(600)\n')
    node = [str(session.executable('plant_node')), '--ros-args', '-p', f'scenario_file:={_scenario(tmp_path)}',
            '-p', 'stop_with_parent:=true']
    launcher = subprocess.Popen([sys.executable, '-c', launcher_code, *node], env=session.session_environment(),
                                stdout=subprocess.PIPE, text=True, cwd=ROOT)
    assert launcher.stdout is not None
    pid = int(launcher.stdout.readline())
    try:
        time.sleep(4.0)  # the node is built and waiting for its graph
        assert alive([pid])
        launcher.kill()
        launcher.wait()
        print(f'stop_with_parent: the node ended {gone_within([pid], BOUND_S):.2f} s after its launcher')
    finally:
        if alive([pid]):
            os.kill(pid, signal.SIGKILL)

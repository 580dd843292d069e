"""An experiment session: every node as its own process, recorded to a bag, then evaluated.

The nodes are the installed executables (``lib/pneumatic_arc/<node>``, what ``ros2 run``
starts), on a fresh ``ROS_DOMAIN_ID`` with localhost-only discovery, so parallel sessions
never hear each other. The session waits for the plant to finish, lets the recorder close its
bag, stops the rest with SIGTERM, and reads the bag back. Ctrl-C stops every node and keeps a
readable bag; a node that dies ends the session with its name, and the bag is kept.
"""

from __future__ import annotations

import contextlib
import json
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pneumatic_arc.experiment import config as config_file
from pneumatic_arc.experiment.scenario import Scenario


class SessionError(RuntimeError):
    """A session could not run to its end; the message names the node and keeps the bag path."""


@dataclass(frozen=True)
class SessionResult:
    """Where the bag is and how long the session took."""

    bag: Path
    wall_time_s: float
    interrupted: bool
    stats: dict[str, Any] = field(default_factory=dict)
    """The plant's timing statistics: real_time_factor, latency_p50_ms, latency_p99_ms, missing_commands."""


def executable(node: str) -> Path:
    """The installed executable of a node: <prefix>/lib/pneumatic_arc/<node>."""
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_prefix
        prefix = Path(get_package_prefix('pneumatic_arc'))
    except (ImportError, PackageNotFoundError):
        msg = 'pneumatic_arc is not installed on the ament path; run `make setup` and `. ./env.sh`.'
        raise SessionError(msg) from None
    path = prefix / 'lib' / 'pneumatic_arc' / node
    if not path.exists():
        msg = f'{path} is missing; run `make setup` to build the package.'
        raise SessionError(msg)
    return path


def git_revision() -> str:
    """The checkout's revision, or 'unknown'."""
    try:
        out = subprocess.run(['git', 'rev-parse', '--short', 'HEAD'], capture_output=True, text=True, check=True,
                             cwd=Path(__file__).parent)
        return out.stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return 'unknown'


def session_environment(domain_id: int | None = None) -> dict[str, str]:
    """The environment of a session's nodes: own domain, localhost discovery only."""
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(domain_id if domain_id is not None else random.SystemRandom().randint(1, 200))
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env.pop('ROS_LOCALHOST_ONLY', None)
    env['PYTHONUNBUFFERED'] = '1'
    return env


def resident_memory_mb(pid: int) -> float | None:
    """VmRSS of a process [MiB] from /proc, or None where it cannot be read."""
    try:
        for line in Path(f'/proc/{pid}/status').read_text().splitlines():
            if line.startswith('VmRSS:'):
                return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


CHAIN = ('plant_node', 'kalman_node', 'trajectory_node', 'arc_node', 'pid_node')
"""The rig side and the control chain: what gets a real-time priority; the recorder stays below."""


def realtime_setup(priority: int, lock_memory: bool) -> dict[str, dict[str, str]]:
    """Per node, the real-time parameters of a session: FIFO ``priority`` for the chain, memory locked if asked."""
    setup: dict[str, dict[str, str]] = {}
    for node in (*CHAIN, 'recorder_node'):
        params = {'lock_memory': str(lock_memory).lower()}
        if priority and node in CHAIN:
            params['realtime_priority'] = str(priority)
        setup[node] = params
    return setup


def session_plan(scenario_path: str, controller: str, bag: Path, params: Path, mode: str,
                 plant_overrides: dict[str, str]) -> tuple[list[str], list[tuple[str, list[str]]]]:
    """The arguments every node gets, and per node (in start order) its own: what
    launch/session.launch.xml gives the same nodes (a test holds the two together)."""
    qos = 'best_effort' if mode == 'realtime' else 'reliable'
    common = ['-p', f'scenario_file:={scenario_path}', '-p', f'sensor_qos:={qos}']
    commands = ['-p', f'command_qos:={qos}']  # the nodes that publish or take valve commands
    controller_node = 'arc_node' if controller == 'arc' else 'pid_node'
    subscribers = 2  # of rig/sample: kalman and recorder (a PID on raw pressure is a third): at least these
    # real time: the recorder on CPU time the chain does not want (SCHED_IDLE; docs/explanation/realtime.md)
    background = str(mode == 'realtime').lower()
    plan = [
        ('recorder_node', [*commands, '-p', f'bag_path:={bag.resolve()}', '-p', f'controller:={controller}',
                           '-p', f'background:={background}',
                           '-p', f'params_files:=[{params.resolve()}]', '-p', f"git_revision:='{git_revision()}'"]),
        ('kalman_node', ['--params-file', str(params)]),
        ('trajectory_node', commands),
        (controller_node, [*commands, '--params-file', str(params)]),
        ('plant_node', [*commands, '-p', f'mode:={mode}', '-p', f'expected_subscribers:={subscribers}',
                        '-p', 'wait_for_recorder:=true',
                        *[arg for k, v in plant_overrides.items() for arg in ('-p', f'{k}:={v}')]]),
    ]
    return common, plan


def composed_plan(plan: list[tuple[str, list[str]]], params: Path, stats_path: Path, *,
                  intra_process: bool = True) -> list[tuple[str, list[str]]]:
    """``plan`` as one process (``composed_session``): the nodes' parameters as global arguments,
    one parameter file, one statistics file; what the launch file's ``composed:=true`` gives it."""
    # a parameter several nodes get (command_qos) once
    pairs = list(dict.fromkeys((extra[i], extra[i + 1]) for _, extra in plan for i in range(0, len(extra), 2)))
    # one process, set up once as the plant asks: a node's own scheduling is not everybody's
    own = ('stats_file:=', 'background:=')
    merged = [arg for flag, value in pairs if flag == '-p' and not value.startswith(own) for arg in (flag, value)]
    merged += ['--params-file', str(params), '-p', f'stats_file:={stats_path}', '-p', 'composed:=true']
    merged += [] if intra_process else ['-p', 'use_intra_process_comms:=false']
    return [('composed_session', merged)]


def run_session(scenario: Scenario, controller: str, bag: Path, *, params_file: Path | None = None,
                mode: str = 'lockstep', compose: bool = False, intra_process: bool = True,
                domain_id: int | None = None,
                timeout_s: float | None = None, quiet: bool = False,
                plant_overrides: dict[str, str] | None = None, respawn: tuple[str, ...] = (),
                wrappers: dict[str, list[str]] | None = None, env_overrides: dict[str, str] | None = None,
                realtime: dict[str, dict[str, str]] | None = None) -> SessionResult:
    """Run one session to its end (see module docstring).

    The nodes read the scenario from ``scenario.path``: a Scenario changed in memory after loading
    is refused, since the graph would run the file's version. A node named in ``respawn`` that dies
    is started again with its parameters (as launch's respawn does) instead of ending the session.
    ``wrappers`` puts a command in front of a node's (``ip netns exec HOST`` runs it on another
    host of a network namespace pair); ``env_overrides`` changes the nodes' environment;
    ``realtime`` gives nodes their real-time set-up parameters (``{node: {'realtime_priority': '20'}}``).
    Composed, the per-period topics are handed over in the process unless ``intra_process`` is False
    (:mod:`pneumatic_arc.nodes.intra_process`).
    """
    from pneumatic_arc.experiment import scenario as scenario_file

    try:
        on_disk = scenario_file.load(scenario.path)
    except scenario_file.ScenarioError as exc:
        raise SessionError(str(exc)) from None
    if on_disk != scenario:
        msg = f'{scenario.path} differs from the scenario passed in; the nodes would run the file. Save it first.'
        raise SessionError(msg)
    if bag.exists():
        msg = f'{bag} exists already, not overwriting; choose another --bag directory.'
        raise SessionError(msg)
    bag.parent.mkdir(parents=True, exist_ok=True)
    params = params_file if params_file is not None else config_file.session_file(controller)
    scenario_path = str(scenario.path.resolve())
    # the nodes' statistics files: read at the end, removed with the directory whatever happens
    with tempfile.TemporaryDirectory(prefix='pneumatic_arc_') as stats_tmp:
        stats_dir = Path(stats_tmp)
        stats_path = stats_dir / 'plant_node.json'
        common, plan = session_plan(scenario_path, controller, bag, params, mode, plant_overrides or {})
        for node, extra in plan:
            extra += ['-p', f'stats_file:={stats_dir / node}.json']
            extra += [arg for k, v in (realtime or {}).get(node, {}).items() for arg in ('-p', f'{k}:={v}')]
        if compose:
            plan = composed_plan(plan, params, stats_path, intra_process=intra_process)
        env = session_environment(domain_id)
        env.update(env_overrides or {})
        output = subprocess.DEVNULL if quiet else None
        processes: dict[str, subprocess.Popen[bytes]] = {}
        commands: dict[str, list[str]] = {}
        restarts: dict[str, int] = {}
        memory: dict[str, list[tuple[float, float]]] = {}
        sampled_at = 0.0
        started = time.monotonic()
        deadline = started + (timeout_s if timeout_s is not None else 60.0 + 20.0 * scenario.duration_s)
        interrupted = False
        try:
            for node, extra in plan:
                cmd = [*(wrappers or {}).get(node, []), str(executable(node)), '--ros-args', *common, *extra]
                commands[node] = cmd
                # the plant's log carries the session's progress (step k/N), so it always reaches the terminal
                shown = None if node in ('plant_node', 'composed_session') else output
                processes[node] = subprocess.Popen(cmd, env=env, stdout=shown, stderr=shown)
            while True:
                time.sleep(0.05)
                plant = processes['composed_session' if compose else 'plant_node'].poll()
                if time.monotonic() - sampled_at > 5.0:
                    sampled_at = time.monotonic()
                    for node, proc in processes.items():
                        rss = resident_memory_mb(proc.pid)
                        if rss is not None:
                            memory.setdefault(node, []).append((sampled_at - started, rss))
                for node, proc in list(processes.items()):
                    code = proc.poll()
                    if code not in (None, 0) and node in respawn:
                        restarts[node] = restarts.get(node, 0) + 1
                        print(f'{node} exited with status {code}; starting it again', file=sys.stderr, flush=True)
                        processes[node] = subprocess.Popen(commands[node], env=env, stdout=output, stderr=output)
                        continue
                    if code == 2:
                        # a start error (the only exit 2 of a node), said by the node in one sentence above
                        msg = (f'{node} refused to start (exit 2, the reason above); no session ran, '
                               f'{bag} holds no data.')
                        raise SessionError(msg)
                    if code not in (None, 0):
                        hint = f'; rebuild it with `pneumatic-arc bag repair {bag}`' if node in (
                            'recorder_node', 'composed_session') else ''
                        reason = _failure(stats_dir / f'{node}.json' if not compose else stats_path)
                        msg = f'{node} exited with status {code}{reason}; the bag so far is kept at {bag}{hint}.'
                        raise SessionError(msg)
                if plant == 0:
                    break
                if time.monotonic() > deadline:
                    msg = f'the session did not finish within {deadline - started:.0f} s; the bag is kept at {bag}.'
                    raise SessionError(msg)
            if not compose:
                with contextlib.suppress(subprocess.TimeoutExpired):
                    processes['recorder_node'].wait(timeout=15.0)
        except KeyboardInterrupt:
            interrupted = True
        finally:
            stop_all(processes)
        stats = json.loads(stats_path.read_text()) if stats_path.exists() else {}
        cpu: dict[str, float | None] = {}
        realtime_got: dict[str, Any] = {}
        for node in processes:
            path = stats_path if node == 'composed_session' else stats_dir / f'{node}.json'
            if path.exists():
                node_stats = json.loads(path.read_text())
                cpu[node] = node_stats.get('cpu_ms_per_period')
                realtime_got[node] = node_stats.get('realtime')
        if cpu and all(v is not None for v in cpu.values()):
            cpu['total'] = sum(v for v in cpu.values() if v is not None)
        stats['cpu_ms_per_period'] = cpu
        stats['realtime_setup'] = realtime_got
        stats['composed'] = compose
        stats['restarts'] = restarts
        stats['memory_mb'] = memory
        return SessionResult(bag, time.monotonic() - started, interrupted, stats)


def _failure(stats_file: Path) -> str:
    """': <why>' when a node wrote why it stopped (the bridge: the rig link lost), else ''."""
    try:
        failure = json.loads(stats_file.read_text()).get('failure')
    except (OSError, ValueError):
        return ''
    return f' ({failure})' if failure else ''


def stop_all(processes: dict[str, subprocess.Popen[bytes]], grace_s: float = 10.0) -> None:
    """SIGTERM every running node (the recorder last), wait, then SIGKILL what is left."""
    order = [n for n in processes if n != 'recorder_node'] + (['recorder_node'] if 'recorder_node' in processes else [])
    for node in order:
        proc = processes[node]
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
    end = time.monotonic() + grace_s
    for node in order:
        proc = processes[node]
        try:
            proc.wait(timeout=max(0.1, end - time.monotonic()))
        except subprocess.TimeoutExpired:
            print(f'{node} ignored SIGTERM; killing it', file=sys.stderr)
            proc.kill()
            proc.wait()

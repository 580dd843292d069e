"""An experiment session: every node as its own process, recorded to a bag, then evaluated.

The nodes are the installed executables (``lib/pneumatic_arc/<node>``, what ``ros2 run``
starts), with localhost-only discovery, on the user's ``ROS_DOMAIN_ID`` or a free domain the
session picks and prints (:mod:`pneumatic_arc.experiment.domains`: two sessions never share one).
The session waits for the plant to finish, lets the recorder close its bag, stops the rest, and
reads the bag back. Its processes are supervised (:mod:`pneumatic_arc.experiment.supervisor`):
however the session ends — Ctrl-C, SIGTERM, SIGHUP, SIGQUIT, SIGKILL, an OOM kill — every node
stops within about a second, the bridge leaves the valves in the safe state, and the bag is
closed, marked partial. A node that dies ends the session with its name, and the bag is kept.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pneumatic_arc.control import registry
from pneumatic_arc.experiment import config as config_file
from pneumatic_arc.experiment import domains
from pneumatic_arc.experiment.scenario import Scenario
from pneumatic_arc.experiment.supervisor import SignalWatch, Supervisor


class SessionError(RuntimeError):
    """A session could not run to its end; the message names the node and keeps the bag path."""


@dataclass(frozen=True)
class SessionResult:
    """Where the bag is and how long the session took."""

    bag: Path
    wall_time_s: float
    stopped_by: int | None
    """The signal that stopped the session early (SIGINT for Ctrl-C), None when it ran to its end."""
    stats: dict[str, Any] = field(default_factory=dict)
    """The plant's timing statistics: real_time_factor, latency_p50_ms, latency_p99_ms, missing_commands."""
    domain_id: int = -1
    killed: tuple[str, ...] = ()
    """Nodes that had not stopped within the stop bound and were killed."""

    @property
    def interrupted(self) -> bool:
        """The session was stopped by a signal before its end."""
        return self.stopped_by is not None

    @property
    def exit_status(self) -> int:
        """What the command exits with: 128 + the signal's number when stopped by one, else 0."""
        return 0 if self.stopped_by is None else 128 + self.stopped_by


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
    """The environment of a session's nodes: ``domain_id`` (default: a scratch domain of its own, for a
    node started alone in a test: :func:`pneumatic_arc.experiment.domains.scratch`), localhost discovery only."""
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(domain_id if domain_id is not None else domains.scratch())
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


CHAIN = ('plant_node', 'kalman_node', 'trajectory_node', *dict.fromkeys(s.node for s in registry.REGISTRY.values()))
"""The rig side and the control chain: what gets a real-time priority; the recorder stays below."""
DEFAULT_MOTION = 'open_loop'
"""Valve A's controller of a session that names none."""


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
                 plant_overrides: dict[str, str], *, motion: str = DEFAULT_MOTION,
                 motion_params: Path | None = None) -> tuple[list[str], list[tuple[str, list[str]]]]:
    """The arguments every node gets, and per node (in start order) its own: what
    launch/session.launch.xml gives the same nodes (a test holds the two together). ``controller``
    drives valve B and ``motion`` valve A (registry names); ``params`` holds the estimator's and valve
    B's controller's sections, ``motion_params`` (if any) valve A's controller's."""
    spec_b, spec_a = registry.spec(controller, 'b'), registry.spec(motion, 'a')
    qos = 'best_effort' if mode == 'realtime' else 'reliable'
    # stop_with_parent: what a launcher other than the session relies on (the session's children have it from
    # fork already, pneumatic_arc.process); given here too, so the launch file and the plan stay one
    # use_sim_time: every node's clock is the session's (the bridge's /clock), as the header stamps are
    common = ['-p', f'scenario_file:={scenario_path}', '-p', f'sensor_qos:={qos}', '-p', 'stop_with_parent:=true',
              '-p', 'use_sim_time:=true']
    commands = ['-p', f'command_qos:={qos}']  # the nodes that publish or take valve commands
    subscribers = 2  # of rig/sample: kalman and recorder (a PID on raw pressure is a third): at least these
    # real time: the recorder on CPU time the chain does not want (SCHED_IDLE; docs/explanation/realtime.md)
    background = str(mode == 'realtime').lower()
    files = [params] + ([motion_params] if motion_params is not None else [])
    motion_files = ['--params-file', str(motion_params)] if motion_params is not None else []
    plan = [
        ('recorder_node', [*commands, '-p', f'bag_path:={bag.resolve()}', '-p', f'controller:={controller}',
                           '-p', f'motion_controller:={motion}', '-p', f'background:={background}',
                           '-p', f"params_files:=[{','.join(str(f.resolve()) for f in files)}]",
                           '-p', f"git_revision:='{git_revision()}'"]),
        ('kalman_node', ['--params-file', str(params), *motion_files]),
        ('trajectory_node', []),
        (spec_a.node, [*commands, *motion_files]),
        (spec_b.node, [*commands, '--params-file', str(params)]),
        ('plant_node', [*commands, '-p', f'mode:={mode}', '-p', f'expected_subscribers:={subscribers}',
                        '-p', 'wait_for_recorder:=true',
                        *[arg for k, v in plant_overrides.items() for arg in ('-p', f'{k}:={v}')]]),
    ]
    return common, plan


def composed_plan(plan: list[tuple[str, list[str]]], params: Path, stats_path: Path, *,
                  intra_process: bool = True, motion_params: Path | None = None) -> list[tuple[str, list[str]]]:
    """``plan`` as one process (``composed_session``): the nodes' parameters as global arguments,
    one parameter file, one statistics file; what the launch file's ``composed:=true`` gives it."""
    # a parameter several nodes get (command_qos) once
    pairs = list(dict.fromkeys((extra[i], extra[i + 1]) for _, extra in plan for i in range(0, len(extra), 2)))
    # one process, set up once as the plant asks: a node's own scheduling is not everybody's
    own = ('stats_file:=', 'background:=')
    merged = [arg for flag, value in pairs if flag == '-p' and not value.startswith(own) for arg in (flag, value)]
    merged += ['--params-file', str(params), '-p', f'stats_file:={stats_path}', '-p', 'composed:=true']
    merged += [] if motion_params is None else ['--params-file', str(motion_params)]
    merged += [] if intra_process else ['-p', 'use_intra_process_comms:=false']
    return [('composed_session', merged)]


@dataclass(frozen=True)
class SessionOptions:
    """How a session runs; every field has the default of ``pneumatic-arc experiment``."""

    params_file: Path | None = None
    """The Kalman filter's and the controller's parameter file (default: config/<controller>.yaml)."""
    motion: str = DEFAULT_MOTION
    """Valve A's controller (a registry name)."""
    motion_params_file: Path | None = None
    """Valve A's controller's parameter file (default: config/<motion>.yaml where it exists)."""
    mode: str = 'lockstep'
    """lockstep | realtime."""
    compose: bool = False
    """Every node in one process (``composed_session``)."""
    intra_process: bool = True
    """Composed: the per-period topics handed over in the process (:mod:`pneumatic_arc.nodes.intra_process`)."""
    domain_id: int | None = None
    """The ROS domain; default: the user's ``ROS_DOMAIN_ID``, else a free one (:mod:`.domains`)."""
    timeout_s: float | None = None
    """The whole session's limit (default: 60 s + 20x the scenario's duration)."""
    quiet: bool = False
    """The nodes' output goes to a log file of each instead of the terminal (a failing node's last lines are
    quoted in the error)."""
    plant_overrides: dict[str, str] = field(default_factory=dict)
    """The bridge's ``-p`` parameters (``backend``, ``rig_address``, ``--bridge-param``)."""
    respawn: tuple[str, ...] = ()
    """Nodes started again with their parameters when they die (as launch's respawn), instead of ending it."""
    wrappers: dict[str, list[str]] = field(default_factory=dict)
    """A command in front of a node's (``ip netns exec HOST`` runs it on another host of a namespace pair)."""
    env_overrides: dict[str, str] = field(default_factory=dict)
    """Changes to the nodes' environment."""
    realtime: dict[str, dict[str, str]] = field(default_factory=dict)
    """Per node, its real-time set-up parameters (:func:`realtime_setup`)."""
    announce: bool = False
    """Print the session's domain before it starts (the CLI; tests keep quiet)."""

    def __post_init__(self) -> None:
        if self.mode not in ('lockstep', 'realtime'):
            msg = f"mode must be 'lockstep' or 'realtime', not {self.mode!r}."
            raise SessionError(msg)


class Session:
    """One session's processes from start to statistics: :meth:`run` (see the module docstring)."""

    BRIDGES = ('plant_node', 'composed_session')
    RECORDERS = ('recorder_node', 'composed_session')
    """Nodes whose death leaves a bag to repair."""

    def __init__(self, scenario: Scenario, controller: str, bag: Path, options: SessionOptions) -> None:
        self.scenario, self.controller, self.bag, self.options = scenario, controller, bag, options
        self.memory: dict[str, list[tuple[float, float]]] = {}
        self._sampled_at = 0.0
        self._started = time.monotonic()
        self._stats_dir = Path('.')
        """Where the nodes write their statistics and (quiet) logs: a temporary directory while :meth:`run` runs."""

    def _check(self) -> None:
        """Refuse before any node starts: a scenario changed in memory, a bag that exists."""
        from pneumatic_arc.experiment import scenario as scenario_file

        try:
            on_disk = scenario_file.load(self.scenario.path)
        except scenario_file.ScenarioError as exc:
            raise SessionError(str(exc)) from None
        if on_disk != self.scenario:
            msg = (f'{self.scenario.path} differs from the scenario passed in; the nodes would run the file. '
                   'Save it first.')
            raise SessionError(msg)
        if self.bag.exists():
            msg = f'{self.bag} exists already, not overwriting; choose another --bag directory.'
            raise SessionError(msg)

    def _plan(self, stats_dir: Path) -> list[tuple[str, list[str]]]:
        """Per node (in start order), its whole command line."""
        o = self.options
        params = o.params_file if o.params_file is not None else config_file.session_file(self.controller)
        motion_params = o.motion_params_file
        if motion_params is None and config_file.session_file(o.motion).exists():
            motion_params = config_file.session_file(o.motion)
        common, plan = session_plan(str(self.scenario.path.resolve()), self.controller, self.bag, params, o.mode,
                                    o.plant_overrides, motion=o.motion, motion_params=motion_params)
        for node, extra in plan:
            extra += ['-p', f'stats_file:={stats_dir / node}.json']
            extra += [arg for k, v in o.realtime.get(node, {}).items() for arg in ('-p', f'{k}:={v}')]
        if o.compose:
            plan = composed_plan(plan, params, stats_dir / 'plant_node.json', intra_process=o.intra_process,
                                 motion_params=motion_params)
        return [(node, [*o.wrappers.get(node, []), str(executable(node)), '--ros-args', *common, *extra])
                for node, extra in plan]

    def run(self) -> SessionResult:
        """Run the session to its end, or until a stop signal; raises SessionError for a node that failed."""
        self._check()
        try:
            lease = domains.lease(self.options.domain_id)
        except domains.DomainError as exc:
            raise SessionError(str(exc)) from None
        if self.options.announce:
            how = ('your ROS_DOMAIN_ID' if lease.chosen_by_user
                   else f'a free one; `export ROS_DOMAIN_ID={lease.domain_id}` in another shell to join')
            print(f'session on ROS domain {lease.domain_id} ({how})', file=sys.stderr, flush=True)
        self.bag.parent.mkdir(parents=True, exist_ok=True)
        # the nodes' statistics files and logs: read at the end, removed with the directory whatever happens
        with tempfile.TemporaryDirectory(prefix='pneumatic_arc_') as tmp, SignalWatch() as signals:
            stats_dir = self._stats_dir = Path(tmp)
            env = {**session_environment(lease.domain_id), **self.options.env_overrides}
            supervisor = Supervisor(env, stats_dir if self.options.quiet else None)
            killed: list[str] = []
            try:
                for node, command in self._plan(stats_dir):
                    supervisor.start(node, command)
                self._watch(supervisor, signals)
            except KeyboardInterrupt:  # a session run outside the main thread has no SignalWatch of its own
                signals.received.append(signal.SIGINT)
            finally:
                killed = supervisor.stop()
                lease.release()
            stats = self._statistics(supervisor, stats_dir)
        return SessionResult(self.bag, time.monotonic() - self._started, signals.first, stats, lease.domain_id,
                             tuple(killed))

    def _watch(self, supervisor: Supervisor, signals: SignalWatch) -> None:
        """Until the bridge has finished (then the recorder has up to 15 s to close its bag), a stop signal,
        a node that failed (SessionError) or the session's time limit."""
        o = self.options
        bridge = 'composed_session' if o.compose else 'plant_node'
        limit = o.timeout_s if o.timeout_s is not None else 60.0 + 20.0 * self.scenario.duration_s
        deadline = self._started + limit
        bridge_done_at: float | None = None
        while not signals.received:
            time.sleep(0.05)
            self._sample_memory(supervisor)
            for node, code in supervisor.exited():
                if code != 0 and node in o.respawn:
                    print(f'{node} exited with status {code}; starting it again', file=sys.stderr, flush=True)
                    supervisor.respawn(node)
                elif code != 0:
                    raise SessionError(self._failure_message(supervisor, node, code))
            running = supervisor.running()
            if bridge not in running and bridge_done_at is None:
                bridge_done_at = time.monotonic()
            if bridge_done_at is not None and ('recorder_node' not in running
                                               or time.monotonic() - bridge_done_at > 15.0):
                return
            if time.monotonic() > deadline:
                msg = f'the session did not finish within {limit:.0f} s; the bag is kept at {self.bag}.'
                raise SessionError(msg)

    def _failure_message(self, supervisor: Supervisor, node: str, code: int) -> str:
        """One sentence for a node that ended with ``code``: what it said last, where the bag is."""
        said = supervisor.log_tail(node)
        said = f': {said.splitlines()[-1]}' if said else ''
        if code == 2:
            # a start error (the only exit 2 of a node), said by the node in one sentence
            where = said or ' (the reason above)'
            return f'{node} refused to start (exit 2){where}; no session ran, {self.bag} holds no data.'
        hint = f'; rebuild it with `pneumatic-arc bag repair {self.bag}`' if node in self.RECORDERS else ''
        stats_name = 'plant_node' if node == 'composed_session' else node
        reason = _failure(self._stats_dir / f'{stats_name}.json')
        return f'{node} exited with status {code}{reason}; the bag so far is kept at {self.bag}{hint}.'

    def _sample_memory(self, supervisor: Supervisor) -> None:
        """Every node's resident memory, every 5 s."""
        now = time.monotonic()
        if now - self._sampled_at <= 5.0:
            return
        self._sampled_at = now
        for node in supervisor.running():
            rss = resident_memory_mb(supervisor.pid(node))
            if rss is not None:
                self.memory.setdefault(node, []).append((now - self._started, rss))

    def _statistics(self, supervisor: Supervisor, stats_dir: Path) -> dict[str, Any]:
        """The bridge's statistics, with every node's CPU per period and real-time set-up, restarts, memory."""
        stats_path = stats_dir / 'plant_node.json'
        stats: dict[str, Any] = json.loads(stats_path.read_text()) if stats_path.exists() else {}
        cpu: dict[str, float | None] = {}
        realtime_got: dict[str, Any] = {}
        for node in supervisor.children:
            path = stats_path if node == 'composed_session' else stats_dir / f'{node}.json'
            if path.exists():
                node_stats = json.loads(path.read_text())
                cpu[node] = node_stats.get('cpu_ms_per_period')
                realtime_got[node] = node_stats.get('realtime')
        if cpu and all(v is not None for v in cpu.values()):
            cpu['total'] = sum(v for v in cpu.values() if v is not None)
        stats['cpu_ms_per_period'] = cpu
        stats['realtime_setup'] = realtime_got
        stats['composed'] = self.options.compose
        stats['restarts'] = supervisor.restarts()
        stats['memory_mb'] = self.memory
        return stats


def run_session(scenario: Scenario, controller: str, bag: Path, **options: Any) -> SessionResult:
    """Run one session to its end (:class:`Session`; ``options`` are :class:`SessionOptions`' fields).

    The nodes read the scenario from ``scenario.path``: a Scenario changed in memory after loading
    is refused, since the graph would run the file's version.
    """
    return Session(scenario, controller, bag, SessionOptions(**options)).run()

def _failure(stats_file: Path) -> str:
    """': <why>' when a node wrote why it stopped (the bridge: the rig link lost), else ''."""
    try:
        failure = json.loads(stats_file.read_text()).get('failure')
    except (OSError, ValueError):
        return ''
    return f' ({failure})' if failure else ''

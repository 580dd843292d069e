"""What the graph, fault and rig tests share: a short scenario, a node beside a test client, kill and respawn."""

from __future__ import annotations

import os
import subprocess
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest

from pneumatic_arc.experiment import domains, scenario, session

ROOT = Path(__file__).resolve().parents[1]
INSTALLED = (ROOT / 'install' / 'pneumatic_arc' / 'lib' / 'pneumatic_arc' / 'plant_node').exists()
needs_install = pytest.mark.skipif(not INSTALLED, reason='no colcon install/ (run make setup)')
SHORT = """name: short_step
duration: 1.2
control_rate: 1000.0
seed: 3
reference:
  type: step
  initial_pa: 250000.0
  final_pa: 330000.0
  time_s: 0.2
  bandwidth_hz: 3.0
motion:
  type: back_and_forth
  start_s: 0.5
  end_s: 1.1
  travel_m: 0.1
metrics:
  start_s: 0.1
"""


def short_file(tmp_path: Path, duration_s: float, motion_end_s: float | None = None) -> Path:
    """SHORT run for ``duration_s`` (motion ending at ``motion_end_s``), written to a file: the
    nodes read their scenario from one."""
    text = SHORT.replace('duration: 1.2', f'duration: {duration_s}')
    if motion_end_s is not None:
        text = text.replace('end_s: 1.1', f'end_s: {motion_end_s}')
    path = tmp_path / 'short_variant.yaml'
    path.write_text(text)
    return path


def session_heard(run: Callable[[int], object], name: str, listen: Callable[[Any], None], *,
                  more: Callable[[], bool] = lambda: True, linger_s: float = 0.2) -> object:
    """``run(domain)`` in a thread while a node ``name`` of this process spins on that domain;
    returns what ``run`` returned (None if it raised). ``listen(node)`` makes its subscriptions;
    the node is also a subscriber of rig/sample, so a session that expects one more
    (``expected_subscribers``) starts its periods only once this process is matched and nothing
    early goes past it. After the session it spins on for up to ``linger_s`` while ``more()``."""
    import rclpy
    from pneumatic_arc_msgs.msg import RigSample

    from pneumatic_arc.nodes.qos import BEST_EFFORT_SENSOR_QOS

    domain = domains.scratch()
    node, saved = enter_domain(session.session_environment(domain), name)
    listen(node)
    node.create_subscription(RigSample, 'rig/sample', lambda _m: None, BEST_EFFORT_SENSOR_QOS)
    outcome: dict[str, object] = {}
    worker = threading.Thread(target=lambda: outcome.setdefault('result', run(domain)))
    worker.start()
    try:
        while worker.is_alive():
            rclpy.spin_once(node, timeout_sec=0.01)
        end = time.monotonic() + linger_s
        while more() and time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.01)
    finally:
        worker.join(timeout=120)
        leave_domain(node, saved)
    return outcome.get('result')


def live_setter(requests: list[tuple[int, str, str, float]], topic: str,
                futures: list[Any]) -> Callable[[Any], None]:
    """A ``listen`` for :func:`session_heard` that does what ``ros2 param set`` does mid-session: each
    request (period, node, parameter, value), in order, goes to the node's parameter service once a
    command on ``topic`` stamped at or past its period is heard; the service calls' futures go into
    ``futures``."""
    from pneumatic_arc_msgs.msg import ValveCommand
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters

    from pneumatic_arc.nodes.qos import COMMAND_QOS

    def listen(node: Any) -> None:
        clients = {name: node.create_client(SetParameters, f'{name}/set_parameters') for _, name, _, _ in requests}

        def on_command(msg: ValveCommand) -> None:
            k = (msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec) // 10**6
            if len(futures) < len(requests) and k >= requests[len(futures)][0]:
                _, name, parameter, value = requests[len(futures)]
                futures.append(clients[name].call_async(SetParameters.Request(parameters=[Parameter(
                    name=parameter, value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value))])))

        node.create_subscription(ValveCommand, topic, on_command, COMMAND_QOS)

    return listen


@contextmanager
def node_and_client(node: str, args: list[str], client_name: str) -> Iterator[tuple[subprocess.Popen[bytes], Any]]:
    """One installed node as its own process on a fresh domain, and an rclpy node of this test beside
    it; on the way out the client leaves the domain and the node is stopped."""
    env = session.session_environment()
    proc = subprocess.Popen([str(session.executable(node)), '--ros-args', *args], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    client, saved = enter_domain(env, client_name)
    try:
        yield proc, client
    finally:
        leave_domain(client, saved)
        if proc.poll() is None:
            proc.terminate()
            proc.wait(timeout=10)


def enter_domain(env: dict[str, str], name: str) -> tuple[Any, dict[str, str | None]]:
    """An rclpy node of this test process on a session's domain (the environment is restored by leave_domain)."""
    import rclpy

    saved = {k: os.environ.get(k) for k in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE')}
    os.environ.update({k: env[k] for k in saved})
    rclpy.init()
    return rclpy.create_node(name), saved


def leave_domain(node: Any, saved: dict[str, str | None]) -> None:
    import rclpy

    node.destroy_node()
    rclpy.shutdown()
    for k, v in saved.items():
        if v is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = v


def call_service(node: Any, client: Any, request: Any, *, attempts: int = 3, timeout_s: float = 10.0) -> Any:
    """A service call, sent again when no answer comes: a request sent just after discovery can be
    lost before the server's response path has matched (every request here is idempotent)."""
    import rclpy
    for _ in range(attempts):
        future = client.call_async(request)
        rclpy.spin_until_future_complete(node, future, timeout_sec=timeout_s)
        if future.done() and future.result() is not None:
            return future.result()
        client.remove_pending_request(future)
    msg = f'no answer from {client.srv_name} after {attempts} tries of {timeout_s:g} s'
    raise AssertionError(msg)


def start_cli(args: list[str]) -> subprocess.Popen[str]:
    """The CLI as a terminal's foreground job: SIGINT at its default even when these tests run in
    the background (a shell starts background jobs with SIGINT ignored, and children inherit it)."""
    import signal
    import sys
    return subprocess.Popen([sys.executable, '-m', 'pneumatic_arc.cli', *args], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


def kill_and_respawn(tmp_path: Path, path: Path, controller: str, node: str, after_s: float) -> session.SessionResult:
    """A lockstep session of the scenario at ``path`` whose ``node`` is SIGKILLed ``after_s`` into its
    run and started again (respawn); returns once the session has ended."""
    import threading

    sc = scenario.load(path)
    outcome: dict[str, object] = {}

    def run() -> None:
        outcome['result'] = session.run_session(sc, controller, tmp_path / 'bag', quiet=True, respawn=(node,))

    worker = threading.Thread(target=run)
    worker.start()
    wait_for_progress(tmp_path / 'bag')
    time.sleep(after_s)
    subprocess.run(['pkill', '-KILL', '-f', f'{node} --ros-args -p scenario_file:={path.resolve()}'], check=True)
    worker.join(timeout=120)
    result = outcome['result']
    assert isinstance(result, session.SessionResult)
    assert result.stats['restarts'] == {node: 1}
    return result


def recorded_commands(bag: Path) -> int:
    """Valve B commands in the bag's MCAP file as it is being written: its records read in sequence
    up to the last complete one (the writer flushes a chunk at least every 0.5 s; the index and the
    summary come only at the end, so the bag reader sees nothing before)."""
    from mcap.records import Channel, Message
    from mcap.stream_reader import StreamReader

    count = 0
    for file in bag.glob('*.mcap'):
        channel = -1
        with file.open('rb') as f:
            try:
                for record in StreamReader(f).records:
                    if isinstance(record, Channel) and record.topic == '/valve_b/command':
                        channel = record.id
                    elif isinstance(record, Message) and record.channel_id == channel:
                        count += 1
            except Exception:  # a chunk cut in the middle of being written: count up to it
                pass
    return count


def wait_for_progress(bag: Path, rows: int = 200, timeout_s: float = 90.0) -> None:
    """Until the session's bag holds ``rows`` valve commands: the session is really running (the
    bag's header comes first, seconds before the first period on a slow start-up). Fails the test
    after ``timeout_s``."""
    end = time.monotonic() + timeout_s
    seen = 0
    while time.monotonic() < end:
        seen = recorded_commands(bag)
        if seen >= rows:
            return
        time.sleep(0.2)
    msg = f'{bag}: {seen} recorded valve commands after {timeout_s:g} s, waiting for {rows}'
    raise AssertionError(msg)

"""The graph split across two hosts: two network namespaces joined by a veth pair.

The plant runs on one host, estimator, trajectory generator, controller and recorder on the
other; DDS discovers across the pair (FastDDS kept to UDPv4, both namespaces sharing /dev/shm,
and a multicast route on the veth). Skipped, with the reason, where namespaces cannot be made.
Only this test's own addresses (10.231.x.0/30 on its own veth pair) are used.
"""

from __future__ import annotations

import os
import random
import shutil
import subprocess
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from graph_support import wait_for_progress

from pneumatic_arc.bag import reader as bag_reader
from pneumatic_arc.experiment import runner, scenario, session

pytestmark = pytest.mark.serial
"""Every test here times a session or the link against the wall clock: `make test` runs them alone."""

ROOT = Path(__file__).resolve().parents[1]
INSTALLED = (ROOT / 'install' / 'pneumatic_arc' / 'lib' / 'pneumatic_arc' / 'plant_node').exists()
SHORT = """name: two_hosts
duration: 1.5
control_rate: 1000.0
seed: 5
reference:
  type: sine
  offset_pa: 300000.0
  amplitude_pa: 30000.0
  frequency_hz: 1.0
  start_s: 0.2
motion:
  type: back_and_forth
  start_s: 0.5
  end_s: 1.4
  travel_m: 0.1
metrics:
  start_s: 0.1
"""


def _run(*args: str) -> None:
    subprocess.run(list(args), check=True, capture_output=True)


def _namespaces_possible() -> str:
    if os.geteuid() != 0:
        return 'network namespaces need root'
    if shutil.which('ip') is None:
        return 'iproute2 (ip) is not installed'
    name = f'pa_probe_{os.getpid()}'
    try:
        _run('ip', 'netns', 'add', name)
        _run('ip', 'netns', 'del', name)
    except (subprocess.CalledProcessError, OSError) as exc:
        return f'cannot create a network namespace here ({exc})'
    return ''


@pytest.fixture
def two_hosts() -> Iterator[tuple[str, str, str]]:
    reason = _namespaces_possible()
    if reason:
        pytest.skip(reason)
    tag = f'{os.getpid() % 10000}'
    rig, lab = f'pa_rig_{tag}', f'pa_lab_{tag}'
    veth_rig, veth_lab = f'par{tag}', f'pal{tag}'
    subnet = random.Random(os.getpid()).randint(1, 250)
    try:
        for ns in (rig, lab):
            _run('ip', 'netns', 'add', ns)
            _run('ip', '-n', ns, 'link', 'set', 'lo', 'up')
        _run('ip', 'link', 'add', veth_rig, 'netns', rig, 'type', 'veth', 'peer', 'name', veth_lab, 'netns', lab)
        for ns, dev, host in ((rig, veth_rig, 1), (lab, veth_lab, 2)):
            _run('ip', '-n', ns, 'addr', 'add', f'10.231.{subnet}.{host}/30', 'dev', dev)
            _run('ip', '-n', ns, 'link', 'set', dev, 'up')
            _run('ip', '-n', ns, 'route', 'add', '224.0.0.0/4', 'dev', dev)
        yield rig, lab, veth_rig
    finally:
        for ns in (rig, lab):
            subprocess.run(['ip', 'netns', 'del', ns], capture_output=True)


def _wrappers(rig: str, lab: str) -> dict[str, list[str]]:
    nodes = ('recorder_node', 'kalman_node', 'trajectory_node', 'open_loop_node', 'arc_node', 'pid_node')
    return {'plant_node': ['ip', 'netns', 'exec', rig], **{n: ['ip', 'netns', 'exec', lab] for n in nodes}}


ACROSS = {'FASTDDS_BUILTIN_TRANSPORTS': 'UDPv4', 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'}


@pytest.mark.skipif(not INSTALLED, reason='no colcon install/ (run make setup)')
@pytest.mark.slow
def test_lockstep_across_two_hosts_equals_one_host(two_hosts: tuple[str, str, str], tmp_path: Path) -> None:
    rig, lab, _ = two_hosts
    path = tmp_path / 's.yaml'
    path.write_text(SHORT)
    sc = scenario.load(path)
    result = session.run_session(sc, 'arc', tmp_path / 'bag', quiet=True, wrappers=_wrappers(rig, lab),
                                 env_overrides=ACROSS, timeout_s=120.0)
    recorded = bag_reader.read(result.bag)
    np.testing.assert_allclose(recorded.data['u_b_v'], runner.run(sc, 'arc').data['u_b_v'], rtol=0, atol=1e-9)
    print(f'two hosts, lockstep: step p50 {result.stats.get("latency_p50_ms", 0):.2f} ms, '
          f'p99 {result.stats.get("latency_p99_ms", 0):.2f} ms')


@pytest.mark.skipif(not INSTALLED, reason='no colcon install/ (run make setup)')
@pytest.mark.slow
def test_cutting_the_link_puts_the_rig_in_its_safe_state_and_restoring_it_resumes(
        two_hosts: tuple[str, str, str], tmp_path: Path) -> None:
    from pneumatic_arc_msgs.msg import RigSample

    rig, lab, veth_rig = two_hosts
    path = tmp_path / 's.yaml'
    path.write_text(SHORT.replace('duration: 1.5', 'duration: 12.0').replace('end_s: 1.4', 'end_s: 11.0'))
    sc = scenario.load(path)
    outcome: dict[str, object] = {}

    def run() -> None:
        try:
            outcome['result'] = session.run_session(sc, 'pid', tmp_path / 'bag', mode='realtime', quiet=True,
                                                    wrappers=_wrappers(rig, lab), env_overrides=ACROSS,
                                                    timeout_s=120.0)
        except session.SessionError as exc:
            outcome['error'] = exc

    worker = threading.Thread(target=run)
    worker.start()
    bag = tmp_path / 'bag'
    wait_for_progress(bag, rows=500)  # the session is running (its start-up can take seconds)
    time.sleep(1.0)
    _run('ip', '-n', rig, 'link', 'set', veth_rig, 'down')  # the cable comes loose
    time.sleep(2.0)
    _run('ip', '-n', rig, 'link', 'set', veth_rig, 'up')
    _run('ip', '-n', rig, 'route', 'add', '224.0.0.0/4', 'dev', veth_rig)
    worker.join(timeout=180)
    assert 'error' not in outcome, outcome
    result = outcome['result']
    assert isinstance(result, session.SessionResult)
    stats = result.stats
    recorded = bag_reader.read(result.bag)
    last = recorded.data['rig_status'][-1000:]
    last = last[np.isfinite(last)]  # (a period whose sample the recorder did not get has none)
    safe_bit = (last.astype(int) & RigSample.STATUS_SAFE_STATE) > 0
    print(f'link cut for 2 s: {stats["safe_state_periods"]} periods in the safe state, '
          f'{stats["missing_commands"]} without a fresh command of {stats["steps"]}; in the last second the '
          f'plant flagged {np.mean(safe_bit):.1%} of its {len(last)} recorded samples safe')
    # bounded on both sides: the 2 s the link was down, less the 50 ms before the timeout, plus the
    # time the middleware takes to find the other side again (a link that never came back: ~8000)
    assert 1900 <= stats['safe_state_periods'] <= 4000
    # and the commands arrive at the plant again: its own samples (recorded across the link) say the
    # valves follow fresh commands, not the safe state, in the last second
    assert len(last) > 500 and np.mean(safe_bit) < 0.05


@pytest.mark.skipif(not INSTALLED, reason='no colcon install/ (run make setup)')
@pytest.mark.slow
def test_bridge_and_rig_target_on_two_hosts_lockstep_equals_one_host(two_hosts: tuple[str, str, str],
                                                                     tmp_path: Path) -> None:
    from pneumatic_arc.rig.target import target_process

    rig, lab, veth_rig = two_hosts
    shown = subprocess.run(['ip', '-n', rig, '-4', '-o', 'addr', 'show', 'dev', veth_rig], capture_output=True,
                           text=True, check=True).stdout
    host = shown.split(' inet ')[1].split('/')[0]
    path = tmp_path / 's.yaml'
    path.write_text(SHORT)
    sc = scenario.load(path)
    with target_process(path, mode='lockstep', stats=tmp_path / 'target.json', listen=f'{host}:5800',
                        wrapper=['ip', 'netns', 'exec', rig]) as (target, _):
        result = session.run_session(sc, 'arc', tmp_path / 'bag', quiet=True, compose=True, timeout_s=120.0,
                                     wrappers={'composed_session': ['ip', 'netns', 'exec', lab]},
                                     plant_overrides={'backend': 'udp', 'rig_address': f'udp://{host}:5800'})
        assert target.wait(timeout=20) == 0
    recorded = bag_reader.read(result.bag)
    reference = runner.run(sc, 'arc')
    np.testing.assert_array_equal(recorded.data['p_b_measured_pa'], reference.data['p_b_measured_pa'])
    np.testing.assert_allclose(recorded.data['u_b_v'], reference.data['u_b_v'], rtol=0, atol=1e-9)
    print(f'bridge and target on two hosts, lockstep: step p50 {result.stats.get("latency_p50_ms", 0):.2f} ms, '
          f'p99 {result.stats.get("latency_p99_ms", 0):.2f} ms')

"""The session's ROS domain: the user's ROS_DOMAIN_ID honoured, a free one picked otherwise, and a domain
held by a running session refused (experiment/domains.py; the lock is a file the kernel releases)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from graph_support import ROOT, needs_install, short_file, start_cli, wait_for_progress

from pneumatic_arc.experiment import domains

# The users' domains below are above both pools a pick comes from (domains.AUTOMATIC, domains.SCRATCH):
# no session or test run beside these picks them.


def test_the_users_domain_is_taken_and_held_until_released() -> None:
    first = domains.lease(environ={'ROS_DOMAIN_ID': '223'})
    try:
        assert (first.domain_id, first.chosen_by_user) == (223, True)
        with pytest.raises(domains.DomainError, match=r'another pneumatic_arc session \(PID \d+\) is running on ROS '
                                                      r'domain 223 \(ROS_DOMAIN_ID\)'):
            domains.lease(environ={'ROS_DOMAIN_ID': '223'})
    finally:
        first.release()
    again = domains.lease(environ={'ROS_DOMAIN_ID': '223'})  # released: free again
    again.release()


def test_a_domain_held_by_another_process_is_refused_until_that_process_ends() -> None:
    holder = subprocess.Popen([sys.executable, '-c', 'import sys, time\n'
                               'from pneumatic_arc.experiment import domains\n'
                               'domains.lease(222); print("held", flush=True); time.sleep(600)'],
                              stdout=subprocess.PIPE, text=True, cwd=ROOT)
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == 'held'
        with pytest.raises(domains.DomainError, match=f'PID {holder.pid}'):
            domains.lease(222)
    finally:
        holder.kill()  # SIGKILL: nobody releases the lock but the kernel
        holder.wait()
    domains.lease(222).release()


def test_without_a_users_domain_a_free_one_is_picked_and_held() -> None:
    leases = [domains.lease(environ={}) for _ in range(5)]
    try:
        ids = [lease.domain_id for lease in leases]
        assert len(set(ids)) == 5 and all(i in domains.AUTOMATIC for i in ids)
        assert not any(lease.chosen_by_user for lease in leases)
    finally:
        for lease in leases:
            lease.release()


def test_a_scratch_domain_is_held_for_this_process_and_refused_to_another() -> None:
    held = domains.scratch()
    assert held in domains.SCRATCH and held not in domains.AUTOMATIC
    mine = domains.lease(held)  # a session of the process that holds it runs there
    assert (mine.domain_id, mine.chosen_by_user) == (held, True)
    mine.release()
    code = f'from pneumatic_arc.experiment import domains\ndomains.lease({held})'
    other = subprocess.run([sys.executable, '-c', code], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert other.returncode != 0 and f'PID {os.getpid()}' in other.stderr
    domains.release_scratch()
    domains.lease(held).release()  # given back: free again


@pytest.mark.parametrize(('value', 'said'), [('abc', 'is not a number'), ('400', 'outside 0..232'),
                                             ('-1', 'outside 0..232')])
def test_a_bad_ros_domain_id_is_one_sentence(value: str, said: str) -> None:
    with pytest.raises(domains.DomainError, match=f'ROS_DOMAIN_ID = .*{said}'):
        domains.lease(environ={'ROS_DOMAIN_ID': value})


def _environ(pid: int) -> dict[str, str]:
    raw = Path(f'/proc/{pid}/environ').read_bytes().split(b'\0')
    return dict(item.decode().split('=', 1) for item in raw if b'=' in item)


@needs_install
@pytest.mark.slow
def test_a_session_runs_on_the_users_domain_and_a_second_one_there_is_refused(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from test_supervision import children_of

    monkeypatch.setenv('ROS_DOMAIN_ID', '221')
    path = short_file(tmp_path, 3.0, motion_end_s=2.5)
    first = start_cli(['experiment', str(path), '--controller', 'pid', '--bag', str(tmp_path / 'first'), '--quiet'])
    try:
        wait_for_progress(tmp_path / 'first', rows=100)
        nodes = children_of(first.pid)
        assert nodes and all(_environ(pid)['ROS_DOMAIN_ID'] == '221' for pid in nodes)
        second = subprocess.run([sys.executable, '-m', 'pneumatic_arc.cli', 'experiment', str(path), '--controller',
                                 'pid', '--bag', str(tmp_path / 'second'), '--quiet'], cwd=ROOT,
                                capture_output=True, text=True, timeout=60)
        assert second.returncode == 2
        assert f'another pneumatic_arc session (PID {first.pid}) is running on ROS domain 221' in second.stderr
        assert not (tmp_path / 'second').exists()  # refused before anything started
        _, err = first.communicate(timeout=120)
    finally:
        if first.poll() is None:
            first.kill()
            first.wait()
    assert first.returncode == 0
    assert 'session on ROS domain 221 (your ROS_DOMAIN_ID)' in err

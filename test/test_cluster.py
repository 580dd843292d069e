"""Sweeps and tuning on Dask: a real scheduler and real worker processes on localhost give the
answers of ``--jobs``; a worker killed mid-sweep changes nothing; a cluster that cannot run the
project's tasks is one sentence and exit 2."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
from graph_support import SHORT

from pneumatic_arc.experiment import config as config_file
from pneumatic_arc.experiment import engine, optuna_search, scenario, sweep

ROOT = Path(__file__).resolve().parents[1]
DASK = Path(sys.executable).with_name('dask')


def free_port() -> int:
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return int(s.getsockname()[1])


def wait_for_workers(address: str, count: int, timeout_s: float = 60.0) -> None:
    from distributed import Client

    with Client(address, timeout=10) as client:
        client.wait_for_workers(count, timeout=timeout_s)


@contextmanager
def dask_cluster(workers: int, *, worker_env: dict[str, str] | None = None
                 ) -> Iterator[tuple[str, list[subprocess.Popen[bytes]]]]:
    """``dask scheduler`` and ``workers`` ``dask worker`` processes (no nanny: a killed worker stays
    dead), started as a user would; every process is stopped on the way out."""
    port = free_port()
    address = f'tcp://127.0.0.1:{port}'
    quiet = {'stdout': subprocess.DEVNULL, 'stderr': subprocess.DEVNULL}
    procs = [subprocess.Popen([str(DASK), 'scheduler', '--host', '127.0.0.1', '--port', str(port),
                               '--no-dashboard'], **quiet)]  # type: ignore[call-overload]
    try:
        time.sleep(1.0)
        procs += [subprocess.Popen([str(DASK), 'worker', address, '--nthreads', '1', '--no-nanny',
                                    '--no-dashboard'], env=worker_env, **quiet)  # type: ignore[call-overload]
                  for _ in range(workers)]
        wait_for_workers(address, workers)
        yield address, procs[1:]
    finally:
        for proc in procs:
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)
        for proc in procs:
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def short_scenario_file(tmp_path: Path) -> Path:
    path = tmp_path / 'short.yaml'
    path.write_text(SHORT.replace('duration: 1.2', 'duration: 0.8').replace('end_s: 1.1', 'end_s: 0.7'))
    return path


def test_a_sweep_on_two_workers_equals_one_process_and_a_killed_worker_changes_nothing(tmp_path: Path) -> None:
    sc = scenario.load(short_scenario_file(tmp_path))
    alone = sweep.sweep(sc, 6, seed=2, jobs=1)
    with dask_cluster(2) as (address, workers):
        assert sweep.sweep(sc, 6, seed=2, cluster=address) == alone
        killed_at: list[int] = []

        def kill_one_worker(done: int) -> None:
            if done == 2:
                workers[0].send_signal(signal.SIGKILL)
                workers[0].wait(timeout=10)
                killed_at.append(done)

        again = sweep.sweep(sc, 6, seed=2, cluster=address, progress=kill_one_worker)
        assert killed_at == [2] and workers[0].returncode == -signal.SIGKILL
        assert again == alone  # the dead worker's tasks were rerun on the other: nothing lost, nothing changed


def test_a_cluster_whose_every_worker_died_is_one_sentence_not_a_hang(tmp_path: Path,
                                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(engine, 'WORKER_WAIT_S', 3.0)
    sc = scenario.load(short_scenario_file(tmp_path))
    with dask_cluster(1) as (address, workers):

        def kill_the_worker(done: int) -> None:
            workers[0].send_signal(signal.SIGKILL)

        with pytest.raises(engine.ClusterError, match=r'every worker of the Dask cluster at .* has gone'):
            sweep.sweep(sc, 3, seed=2, cluster=address, progress=kill_the_worker)


def test_sweep_json_is_identical_on_a_local_cluster_and_on_jobs(tmp_path: Path) -> None:
    path = short_scenario_file(tmp_path)
    base = [sys.executable, '-m', 'pneumatic_arc.cli', 'sweep', str(path), '--variants', '2', '--json']
    jobs = subprocess.run([*base, '--jobs', '2'], cwd=ROOT, capture_output=True, text=True, check=True)
    local = subprocess.run([*base, '--cluster', 'local:2'], cwd=ROOT, capture_output=True, text=True, check=True)
    assert local.stdout == jobs.stdout and '"runs"' in jobs.stdout


def test_tuning_gives_one_answer_on_one_process_two_and_a_local_cluster(tmp_path: Path) -> None:
    sc = scenario.load(short_scenario_file(tmp_path))
    cfg = config_file.load(config_file.session_file('pid'))
    one = optuna_search.tune('pid', [sc], cfg, budget=6, sampler='cmaes', seed=3, batch=3, jobs=1)
    two = optuna_search.tune('pid', [sc], cfg, budget=6, sampler='cmaes', seed=3, batch=3, jobs=2)
    cluster = optuna_search.tune('pid', [sc], cfg, budget=6, sampler='cmaes', seed=3, batch=3, cluster='local:2')
    assert one == two == cluster
    assert len({tuple(t.values.values()) for t in one}) == 6  # six different candidates, not one repeated


def refused(tmp_path: Path, cluster: str) -> subprocess.CompletedProcess[str]:
    done = subprocess.run([sys.executable, '-m', 'pneumatic_arc.cli', 'sweep', str(short_scenario_file(tmp_path)),
                           '--variants', '1', '--cluster', cluster], cwd=ROOT, capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 2 and 'Traceback' not in done.stderr, done.stderr
    assert len(done.stderr.strip().splitlines()) == 1, done.stderr
    return done


@pytest.mark.parametrize(('cluster', 'needle'), [('local:0', 'at least one worker'),
                                                 ('tcp://127.0.0.1', 'local:N or tcp://HOST:PORT'),
                                                 ('dask', 'local:N or tcp://HOST:PORT')])
def test_a_bad_cluster_address_is_one_sentence(tmp_path: Path, cluster: str, needle: str) -> None:
    assert needle in refused(tmp_path, cluster).stderr


def test_a_scheduler_that_cannot_be_reached_is_one_sentence(tmp_path: Path) -> None:
    address = f'tcp://127.0.0.1:{free_port()}'
    assert f'cannot reach a Dask scheduler at {address}' in refused(tmp_path, address).stderr


def test_workers_that_lack_the_project_are_one_sentence(tmp_path: Path) -> None:
    bare = {k: v for k, v in os.environ.items() if k != 'PYTHONPATH'}  # the venv, but not the project
    with dask_cluster(1, worker_env=bare) as (address, _):
        done = refused(tmp_path, address)
    assert 'cannot import pneumatic_arc' in done.stderr and 'env.sh' in done.stderr


@contextmanager
def tcp_server(greeting: bytes | None) -> Iterator[str]:
    """A TCP server on localhost that sends ``greeting`` to each connection (None: says nothing), reads
    what comes and keeps the connection open: what an SSH daemon or a silent service looks like."""
    import threading

    listener = socket.create_server(('127.0.0.1', 0))
    listener.settimeout(0.2)
    held: list[socket.socket] = []
    stop = threading.Event()

    def serve() -> None:
        while not stop.is_set():
            try:
                connection, _ = listener.accept()
            except TimeoutError:
                continue
            held.append(connection)
            if greeting is not None:
                connection.sendall(greeting)

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    try:
        yield f'tcp://127.0.0.1:{listener.getsockname()[1]}'
    finally:
        stop.set()
        thread.join(timeout=5)
        for connection in held:
            connection.close()
        listener.close()


def test_a_server_that_is_not_a_dask_scheduler_is_one_sentence(tmp_path: Path) -> None:
    with tcp_server(b'SSH-2.0-OpenSSH_9.6p1 Ubuntu-3ubuntu13\r\n') as address:
        started = time.monotonic()
        done = refused(tmp_path, address)
        took = time.monotonic() - started
    assert f'the server at {address} does not answer as a Dask scheduler does' in done.stderr
    assert took < 30.0  # Python's start and the imports; no waiting


def test_a_silent_server_is_given_up_within_the_stated_timeout(tmp_path: Path) -> None:
    with tcp_server(None) as address:
        started = time.monotonic()
        done = refused(tmp_path, address)
        took = time.monotonic() - started
    assert (f'the server at {address} accepted a connection but sent no Dask greeting within '
            f'{engine.CONNECT_TIMEOUT_S:g} s') in done.stderr
    assert engine.CONNECT_TIMEOUT_S <= took < engine.CONNECT_TIMEOUT_S + 20.0  # not the minutes Dask waited


def test_the_greeting_check_lets_a_real_scheduler_through() -> None:
    with dask_cluster(1) as (address, _):
        engine.greet(address)  # a Dask scheduler's handshake: no error

"""Where independent runs execute: here, a local process pool (``--jobs N``) or Dask (``--cluster``).

A caller hands over a list of independent, seeded tasks and takes the results back in the order of
the list, whatever order they finished in. So the answer never depends on where the tasks ran:
``--jobs 1``, ``--jobs 2``, ``--cluster local:2`` and a remote cluster give identical results.

``--cluster local:N`` starts a Dask cluster of N worker processes (one thread each) on this machine
and stops it at the end. ``--cluster tcp://HOST:PORT`` uses a scheduler the user started, with its
workers, from the project's environment::

    . ./env.sh && dask scheduler --port 8786 &
    . ./env.sh && dask worker tcp://HOST:8786 --nworkers 2 --nthreads 1 &

A worker that dies has its tasks rerun on the others (Dask's own rescheduling); every task is
seeded, so the result is unchanged. Before any task is sent, the scheduler and every worker are
asked which pneumatic_arc they import: one that has none, or another version, is a
:class:`ClusterError` (one sentence for the user), not a failed run an hour later. Before Dask
is handed the address, the server there must greet as a Dask scheduler does (it sends its
handshake first) within :data:`CONNECT_TIMEOUT_S`: Dask itself reads the first 8 bytes of any
server as a frame length (an SSH server's ``SSH-2.0-`` asks it to allocate 2.82 EiB) and waits
for a silent one for ever.

Local worker processes are bounded by the machine: at most :func:`usable_cpus` of them
(``--jobs`` or ``local:N`` beyond that is capped, :func:`cpu_cap_note` says so), and they start
as work needs them: a pool of as many processes as the tasks handed over, grown when a later
batch has more (``tune --budget 1 --jobs 2`` starts one process).
"""

from __future__ import annotations

import contextlib
import logging
import os
import re
import socket
import struct
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import Any, TypeVar

from pneumatic_arc import __version__

T = TypeVar('T')
R = TypeVar('R')
Map = Callable[[Callable[[T], R], Sequence[T]], Iterator[R]]
"""``map(fn, items)``: the results of ``fn`` on every item, in the order of ``items``."""

CONNECT_TIMEOUT_S = 10.0
"""How long to try to reach a ``tcp://`` scheduler before giving up."""
WORKER_WAIT_S = 30.0
"""How long to wait for a ``tcp://`` scheduler to have at least one worker, at the start or after
every worker has gone mid-run."""
POLL_S = 1.0
"""How often a waiting command asks the scheduler whether it still has workers."""
GREETING_MAX_BYTES = 65536
"""Longest handshake a Dask scheduler's greeting may announce (its own is 58 bytes: three settings)."""
GREETING_MAX_FRAMES = 16
_VERSION_PROBE = "__import__('pneumatic_arc').__version__"


class ClusterError(ValueError):
    """The cluster cannot run the project's tasks; the message is one sentence saying what to do."""


def usable_cpus() -> int:
    """CPUs this process may run on: its affinity mask (``taskset``, a container's cpuset)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def worker_processes(jobs: int) -> int:
    """Local worker processes for ``jobs``: at most :func:`usable_cpus` (1: the command's own process)."""
    return max(1, min(jobs, usable_cpus()))


def cpu_cap_note(jobs: int, cluster: str | None) -> str | None:
    """The line that says ``--jobs N`` (or ``--cluster local:N``) asks for more processes than this
    machine has CPUs for, and how many run; None when it does not."""
    asked, flag = jobs, f'--jobs {jobs}'
    if cluster is not None:
        how, where = parse_cluster(cluster)
        if how != 'local':
            return None
        asked, flag = int(where), f'--cluster {cluster}'
    cpus = usable_cpus()
    if asked <= cpus:
        return None
    return (f'{flag} asks for more worker processes than the {cpus} CPUs this command may use: running at most '
            f'{cpus} (the results are the same).')


def parse_cluster(text: str) -> tuple[str, int | str]:
    """``'local:N'`` -> ``('local', N)``; ``'tcp://HOST:PORT'`` -> ``('tcp', text)``."""
    local = re.fullmatch(r'local:(\d+)', text)
    if local:
        workers = int(local.group(1))
        if workers < 1:
            raise ClusterError(f'--cluster local:N needs at least one worker, not {text!r}.')
        return 'local', workers
    if re.fullmatch(r'tcp://[^:/\s]+:\d+', text):
        return 'tcp', text
    raise ClusterError(f'--cluster must be local:N or tcp://HOST:PORT, not {text!r}.')


@contextlib.contextmanager
def executor(jobs: int = 1, cluster: str | None = None) -> Iterator[Map[Any, Any]]:
    """A :data:`Map` over ``jobs`` local processes (1: in this process) or over ``cluster``."""
    if cluster is not None:
        with _dask(cluster) as run:
            yield run
    elif worker_processes(jobs) > 1:
        pool = OnDemandPool(worker_processes(jobs))
        try:
            yield pool.map
        finally:
            pool.close()
    else:
        yield lambda fn, items: map(fn, items)


class OnDemandPool:
    """Worker processes started as work needs them: a :class:`ProcessPoolExecutor` of as many
    processes as the tasks of a :meth:`map`, at most ``limit``, made again larger when a later map
    has more tasks (the processes are forked from this one, all at the pool's first task)."""

    def __init__(self, limit: int) -> None:
        self.limit = limit
        self.size = 0
        """Worker processes of the pool now (0: none started)."""
        self._pool: ProcessPoolExecutor | None = None

    def map(self, fn: Callable[[T], R], items: Iterable[T]) -> Iterator[R]:
        """``fn`` on every item in worker processes, the results in the order of ``items``."""
        tasks = list(items)
        wanted = min(self.limit, len(tasks))
        if wanted > self.size:
            self.close()
            self._pool, self.size = ProcessPoolExecutor(max_workers=wanted), wanted
        if self._pool is None:
            return iter(())
        return self._pool.map(fn, tasks)

    def close(self) -> None:
        """Stop the worker processes (tasks not started are cancelled)."""
        if self._pool is not None:
            self._pool.shutdown(cancel_futures=True)
        self._pool, self.size = None, 0


@contextlib.contextmanager
def _dask(cluster: str) -> Iterator[Map[Any, Any]]:
    how, where = parse_cluster(cluster)
    try:
        import distributed
    except ImportError:
        raise ClusterError('--cluster needs Dask distributed: run make setup (requirements.txt has it).') from None
    with contextlib.ExitStack() as stack:
        if how == 'local':
            local = distributed.LocalCluster(n_workers=worker_processes(int(where)), threads_per_worker=1,
                                             processes=True,
                                             dashboard_address=None, silence_logs=logging.ERROR)
            stack.enter_context(local)
            client = stack.enter_context(distributed.Client(local))
        else:
            greet(str(where))
            try:
                client = stack.enter_context(distributed.Client(str(where), timeout=CONNECT_TIMEOUT_S))
            except OSError:
                raise ClusterError(f'cannot reach a Dask scheduler at {where} within {CONNECT_TIMEOUT_S:g} s: '
                                   'start one with `dask scheduler` or check the address.') from None
            try:
                client.wait_for_workers(1, timeout=WORKER_WAIT_S)
            except TimeoutError:
                raise ClusterError(f'the Dask scheduler at {where} has had no workers for {WORKER_WAIT_S:g} s: '
                                   'start some with `dask worker`.') from None
            _check_environment(client, str(where))

        def run(fn: Callable[[Any], Any], items: Sequence[Any]) -> Iterator[Any]:
            futures = client.map(fn, list(items), pure=False)
            try:
                for future in futures:
                    yield _result(client, future, cluster)
            finally:
                client.cancel(futures)

        yield run


def greet(where: str) -> None:
    """Return once the server at ``where`` (``tcp://HOST:PORT``) greets as a Dask scheduler does, within
    :data:`CONNECT_TIMEOUT_S`; else a :class:`ClusterError` saying what the server did instead.

    A Dask peer sends its handshake as soon as a connection is open: an 8-byte length, then frames
    (their count and lengths, 8 bytes each, then a msgpack mapping). The connection is closed
    after it, which the scheduler logs as a connection closed before its handshake completed.
    """
    host, _, port = where.removeprefix('tcp://').rpartition(':')
    deadline = time.monotonic() + CONNECT_TIMEOUT_S
    try:
        connection = socket.create_connection((host, int(port)), timeout=CONNECT_TIMEOUT_S)
    except OSError:
        raise ClusterError(f'cannot reach a Dask scheduler at {where} within {CONNECT_TIMEOUT_S:g} s: '
                           'start one with `dask scheduler` or check the address.') from None
    with connection:
        try:
            (length,) = struct.unpack('<Q', _receive(connection, 8, deadline))
            if not 16 <= length <= GREETING_MAX_BYTES:
                raise ValueError(length)
            body = _receive(connection, length, deadline)
            (frames,) = struct.unpack_from('<Q', body)
            sizes = struct.unpack_from(f'<{frames}Q', body, 8) if 1 <= frames <= GREETING_MAX_FRAMES else ()
            if not sizes or 8 * (1 + frames) + sum(sizes) != length or body[8 * (1 + frames)] >> 4 not in (8, 0xD):
                raise ValueError(frames)  # a msgpack map starts 0x8N (fixmap) or 0xDE/0xDF
        except TimeoutError:
            raise ClusterError(f'the server at {where} accepted a connection but sent no Dask greeting within '
                               f'{CONNECT_TIMEOUT_S:g} s: it is not a Dask scheduler; check the address.') from None
        except (OSError, ValueError, struct.error):
            raise ClusterError(f'the server at {where} does not answer as a Dask scheduler does: check the address '
                               '(`dask scheduler` prints the one to use).') from None


def _receive(connection: socket.socket, count: int, deadline: float) -> bytes:
    """Exactly ``count`` bytes from ``connection`` by ``deadline`` (monotonic); TimeoutError after it,
    ValueError if the peer closes first."""
    data = bytearray()
    while len(data) < count:
        left = deadline - time.monotonic()
        if left <= 0:
            raise TimeoutError
        connection.settimeout(left)
        chunk = connection.recv(count - len(data))
        if not chunk:
            raise ValueError('closed')
        data += chunk
    return bytes(data)


def _result(client: Any, future: Any, where: str) -> Any:
    """``future``'s result; a :class:`ClusterError` once the cluster has had no worker for
    :data:`WORKER_WAIT_S` (Dask itself would wait for one for ever)."""
    alone_since: float | None = None
    while True:
        try:
            return future.result(timeout=POLL_S)
        except TimeoutError:
            if client.nthreads():
                alone_since = None
            elif alone_since is None:
                alone_since = time.monotonic()
            elif time.monotonic() - alone_since > WORKER_WAIT_S:
                raise ClusterError(f'every worker of the Dask cluster at {where} has gone and none came back in '
                                   f'{WORKER_WAIT_S:g} s: start workers with `dask worker` and run the command '
                                   'again.') from None


def _check_environment(client: Any, where: str) -> None:
    """Every worker and the scheduler import this pneumatic_arc (the scheduler unpickles the tasks too)."""
    found: dict[str, Any] = client.run(eval, _VERSION_PROBE, on_error='return')
    try:
        found['the scheduler'] = client.run_on_scheduler(eval, _VERSION_PROBE)
    except Exception as exc:
        found['the scheduler'] = exc
    for who, answer in found.items():
        if isinstance(answer, BaseException):
            raise ClusterError(f'{who} of the Dask cluster at {where} cannot import pneumatic_arc ({answer}): '
                               'start scheduler and workers after `. ./env.sh` in the project.')
        if answer != __version__:
            raise ClusterError(f'{who} of the Dask cluster at {where} runs pneumatic_arc {answer}, this command '
                               f'{__version__}: start scheduler and workers from the same project.')

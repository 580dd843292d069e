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
:class:`ClusterError` (one sentence for the user), not a failed run an hour later.
"""

from __future__ import annotations

import contextlib
import logging
import re
import time
from collections.abc import Callable, Iterator, Sequence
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
_VERSION_PROBE = "__import__('pneumatic_arc').__version__"


class ClusterError(ValueError):
    """The cluster cannot run the project's tasks; the message is one sentence saying what to do."""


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
    elif jobs > 1:
        pool = ProcessPoolExecutor(max_workers=jobs)
        try:
            yield lambda fn, items: pool.map(fn, items)
        finally:
            pool.shutdown(cancel_futures=True)
    else:
        yield lambda fn, items: map(fn, items)


@contextlib.contextmanager
def _dask(cluster: str) -> Iterator[Map[Any, Any]]:
    how, where = parse_cluster(cluster)
    try:
        import distributed
    except ImportError:
        raise ClusterError('--cluster needs Dask distributed: run make setup (requirements.txt has it).') from None
    with contextlib.ExitStack() as stack:
        if how == 'local':
            local = distributed.LocalCluster(n_workers=int(where), threads_per_worker=1, processes=True,
                                             dashboard_address=None, silence_logs=logging.ERROR)
            stack.enter_context(local)
            client = stack.enter_context(distributed.Client(local))
        else:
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

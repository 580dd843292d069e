"""The ROS domain a session runs on, leased host-wide so that two sessions never share one.

A session on a domain holds an exclusive ``flock`` on ``<LOCK_DIR>/<domain>.lock`` for its whole life
(the kernel releases it however the session ends, SIGKILL included), with its PID written inside.
The user's ``ROS_DOMAIN_ID`` is taken when set (a session already on it is an error that names it);
otherwise a free domain of :data:`AUTOMATIC` is picked at random and the session prints it, so
``ros2 topic echo`` in another shell joins with ``export ROS_DOMAIN_ID=N``.

What the lease cannot see is another ROS program on the domain that is not a pneumatic_arc session:
DDS discovery of node names takes longer than a session should wait to start (a probe listening
0.1-1.0 s heard a node already there in 4 of 12 tries here), so it is not used as a check.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import random
from dataclasses import dataclass
from pathlib import Path

LOCK_DIR = Path('/tmp/pneumatic_arc_domains')
AUTOMATIC = range(1, 102)
"""Domains a session picks from by itself: 0 is everybody's default; 1-101 are the IDs the ROS 2 docs
call safe on Linux (higher ones can meet the ephemeral port range)."""
SCRATCH = range(102, 201)
"""Domains for a node started alone (a test, a tool: :func:`scratch`), leased as a session's are, so that
tests run side by side never meet each other or a session; a session never picks one by itself."""
MAX_DOMAIN_ID = 232
"""The largest ROS_DOMAIN_ID rmw accepts."""


class DomainError(ValueError):
    """The domain the user asked for is not usable (one sentence)."""


@dataclass
class DomainLease:
    """A domain held by this process until :meth:`release` (or the process ends)."""

    domain_id: int
    chosen_by_user: bool
    _fd: int

    def release(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)  # closing the file releases the lock
            self._fd = -1


_scratch_leases: list[DomainLease] = []
"""What :func:`scratch` leased in this process and :func:`release_scratch` gives back."""


def _try_lock(domain_id: int) -> int | None:
    """The open, exclusively locked lock file of ``domain_id``, or None when another session holds it."""
    LOCK_DIR.mkdir(mode=0o1777, exist_ok=True)
    path = LOCK_DIR / f'{domain_id}.lock'
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        return None
    os.ftruncate(fd, 0)
    os.write(fd, f'{os.getpid()}\n'.encode())
    return fd


def holder(domain_id: int) -> str:
    """Who holds the domain, as the lock file says ('PID N' or 'another session')."""
    with contextlib.suppress(OSError, ValueError):
        return f'PID {int((LOCK_DIR / f"{domain_id}.lock").read_text().split()[0])}'
    return 'another session'


def parse_domain_id(text: str, source: str = 'ROS_DOMAIN_ID') -> int:
    """``text`` as a domain ID 0..232, else one sentence naming ``source``."""
    try:
        value = int(text.strip())
    except ValueError:
        raise DomainError(f'{source} = {text!r} is not a number; a ROS domain is 0..{MAX_DOMAIN_ID}.') from None
    if not 0 <= value <= MAX_DOMAIN_ID:
        raise DomainError(f'{source} = {value} is outside 0..{MAX_DOMAIN_ID}.')
    return value


def lease(domain_id: int | None = None, environ: dict[str, str] | None = None) -> DomainLease:
    """The session's domain: ``domain_id`` if given, else the user's ``ROS_DOMAIN_ID``, else a free one."""
    given = os.environ.get('ROS_DOMAIN_ID', '') if environ is None else environ.get('ROS_DOMAIN_ID', '')
    wanted = domain_id
    source = 'the domain asked for'
    if wanted is None and given.strip():
        wanted = parse_domain_id(given)
        source = 'ROS_DOMAIN_ID'
    if wanted is not None and any(held.domain_id == wanted for held in _scratch_leases):
        return DomainLease(wanted, True, -1)  # this process holds it already (scratch): the session runs on it
    if wanted is not None:
        fd = _try_lock(wanted)
        if fd is None:
            msg = (f'another pneumatic_arc session ({holder(wanted)}) is running on ROS domain {wanted} '
                   f'({source}); wait for it, or unset ROS_DOMAIN_ID to have a free domain picked.')
            raise DomainError(msg)
        return DomainLease(wanted, True, fd)
    return _lease_free(AUTOMATIC)


def _lease_free(pool: range) -> DomainLease:
    """A free domain of ``pool``, picked at random (not the lowest: two pickers meet less)."""
    candidates = list(pool)
    random.SystemRandom().shuffle(candidates)
    for candidate in candidates:
        fd = _try_lock(candidate)
        if fd is not None:
            return DomainLease(candidate, False, fd)
    msg = f'every ROS domain {pool.start}..{pool.stop - 1} has a pneumatic_arc session on it; wait for one.'
    raise DomainError(msg)


def scratch() -> int:
    """A free domain of :data:`SCRATCH` for a node started alone, held until :func:`release_scratch` (the
    test's end) or the end of the process."""
    lease = _lease_free(SCRATCH)
    _scratch_leases.append(lease)
    return lease.domain_id


def release_scratch() -> None:
    """Give back every domain :func:`scratch` leased."""
    while _scratch_leases:
        _scratch_leases.pop().release()

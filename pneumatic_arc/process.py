"""A process that ends with its parent: what Linux gives for it (``prctl(PR_SET_PDEATHSIG)``).

A session's nodes must never outlive the session: if the session process dies in a way it cannot
handle (SIGKILL, an OOM kill), the kernel sends each node the signal set here, and the node stops
as it does on Ctrl-C (the bridge puts the valves in the safe state, the recorder closes its bag).
Two ways in, one call:

- the session sets it in each child between fork and exec (:func:`die_with_parent` from
  ``preexec_fn``, :mod:`pneumatic_arc.experiment.supervisor`): no window in which the session can
  die unnoticed;
- a node started by another launcher (``ros2 launch``) sets it on itself at start-up when its
  parameter ``stop_with_parent`` is true (:class:`pneumatic_arc.nodes.runtime.Runtime`).

The signal is sent when the *thread* that started the child ends, not only the process: a session
started from a worker thread must keep that thread until its nodes are gone (it does: it waits).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import signal

PR_SET_PDEATHSIG = 1
"""linux/prctl.h: the signal the calling process gets when its parent (thread) dies."""
PR_GET_PDEATHSIG = 2

PARENT_AT_START = os.getppid()
"""The parent this process had when pneumatic_arc was imported (before any node was built)."""
_LIBC = ctypes.CDLL(ctypes.util.find_library('c') or 'libc.so.6', use_errno=True)
"""Loaded at import: between fork and exec only the call itself runs (no library look-up)."""
_prctl = _LIBC.prctl


def die_with_parent(sig: int = signal.SIGTERM, parent_pid: int | None = None) -> bool:
    """Ask the kernel for ``sig`` when the parent dies; False if the parent is already gone.

    ``parent_pid``: the parent this process was started by (the session passes its own PID). When
    the parent died before the call, the process has been handed to another (init or a subreaper):
    then there is nobody to wait for, and the caller must stop. Without ``parent_pid`` only the
    request is made.
    """
    if _prctl(PR_SET_PDEATHSIG, int(sig), 0, 0, 0) != 0:
        raise OSError(ctypes.get_errno(), f'prctl(PR_SET_PDEATHSIG): {os.strerror(ctypes.get_errno())}')
    return parent_pid is None or os.getppid() == parent_pid


def stop_with_parent() -> None:
    """SIGTERM to this process when its parent ends; at once if the parent ended already (the
    process's stop-signal handlers must be in place: the node then stops as on Ctrl-C)."""
    if not die_with_parent(signal.SIGTERM, PARENT_AT_START):
        os.kill(os.getpid(), signal.SIGTERM)


def parent_death_signal() -> int:
    """The signal this process gets when its parent dies (0: none)."""
    value = ctypes.c_int(0)
    if _prctl(PR_GET_PDEATHSIG, ctypes.byref(value), 0, 0, 0) != 0:
        raise OSError(ctypes.get_errno(), f'prctl(PR_GET_PDEATHSIG): {os.strerror(ctypes.get_errno())}')
    return value.value

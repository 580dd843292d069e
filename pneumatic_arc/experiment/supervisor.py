"""The processes of one session: started, watched, respawned and stopped together.

A session owns every process it starts, and none of them outlives it:

- each node runs in a process group of its own (so a terminal's Ctrl-C reaches the session, which
  stops the nodes in order, and a stop reaches whatever a node started) and asks the kernel, between
  fork and exec, for SIGTERM when the session dies (:func:`pneumatic_arc.process.die_with_parent`):
  a SIGKILL or an OOM kill of the session still stops every node, each as it stops on Ctrl-C;
- the session's own stop signals (SIGINT, SIGTERM, SIGHUP, SIGQUIT) are recorded, not raised
  (:class:`SignalWatch`): a second Ctrl-C cannot cut the stop short, so the bag is still closed;
- :meth:`Supervisor.stop` sends SIGTERM to every node at once (as the kernel does when the session
  dies; a node on idle time is first put back on the normal policy, so that it gets the CPU), gives
  them :data:`STOP_BOUND_S` for their orderly stop (the bridge answers with the safe state until the
  rig shows it, the recorder takes the bridge's last messages and closes the bag), and SIGKILLs what
  is left.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import threading
import time
from collections.abc import Collection, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from types import FrameType
from typing import IO

from pneumatic_arc.process import die_with_parent
from pneumatic_arc.realtime import leave_background

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT)
"""What stops a session as Ctrl-C does (SIGKILL cannot be caught: the nodes' parent-death signal covers it)."""
STOP_BOUND_S = 2.0
"""After SIGTERM, how long the nodes have for their orderly stop before they are killed. They take
0.3-0.6 s (test_supervision.py prints it); the valves are in the safe state within a few periods of
the signal, so the bound protects the bag (a killed recorder leaves one to repair), not the rig."""


def signal_name(sig: int) -> str:
    """'SIGTERM' for 15."""
    return signal.Signals(sig).name


class SignalWatch(contextlib.AbstractContextManager['SignalWatch']):
    """While entered (in the main thread), the stop signals are recorded in :attr:`received`, in order.

    Outside the main thread Python cannot install handlers: then nothing is installed, and a
    KeyboardInterrupt in the main thread is the caller's to handle.
    """

    def __init__(self) -> None:
        self.received: list[int] = []
        self._saved: dict[int, object] = {}

    def __enter__(self) -> SignalWatch:
        if threading.current_thread() is threading.main_thread():
            for sig in STOP_SIGNALS:
                self._saved[sig] = signal.signal(sig, self._on_signal)
        return self

    def _on_signal(self, sig: int, _frame: FrameType | None) -> None:
        self.received.append(sig)

    def __exit__(self, *exc: object) -> None:
        for sig, handler in self._saved.items():
            signal.signal(sig, handler)  # type: ignore[arg-type]
        self._saved.clear()

    @property
    def first(self) -> int | None:
        """The signal that stopped the session, if any."""
        return self.received[0] if self.received else None


@dataclass
class Child:
    """One node's process, how to start it again, and where its output goes."""

    name: str
    command: list[str]
    process: subprocess.Popen[bytes]
    log: Path | None = None
    restarts: int = 0


@dataclass
class Supervisor:
    """Every process of a session (module docstring).

    ``env``: the nodes' environment. ``log_dir``: where each node's output goes (``<node>.log``)
    when it is not ``shown`` on the terminal; ``None`` shows every node's output.
    """

    env: dict[str, str]
    log_dir: Path | None = None
    shown: Collection[str] = ()
    children: dict[str, Child] = field(default_factory=dict)

    def start(self, name: str, command: list[str]) -> None:
        """Start (or start again) the node ``name`` as ``command``."""
        log = None if self.log_dir is None or name in self.shown else self.log_dir / f'{name}.log'
        parent = os.getpid()

        def child_setup() -> None:
            # between fork and exec: SIGTERM when the session dies; a session already gone means stop now
            if not die_with_parent(signal.SIGTERM, parent):
                os._exit(1)

        with self._output(log) as out:
            process = subprocess.Popen(command, env=self.env, stdin=subprocess.DEVNULL, stdout=out, stderr=out,
                                       process_group=0, preexec_fn=child_setup)
        old = self.children.get(name)
        self.children[name] = Child(name, command, process, log, old.restarts + 1 if old else 0)

    @staticmethod
    @contextlib.contextmanager
    def _output(log: Path | None) -> Iterator[IO[bytes] | None]:
        if log is None:
            yield None
            return
        with log.open('ab') as f:
            yield f

    def respawn(self, name: str) -> None:
        """Start the node ``name`` again with its command (as launch's respawn does)."""
        self.start(name, self.children[name].command)

    def exited(self) -> list[tuple[str, int]]:
        """(node, exit status) of every node that has ended, in start order."""
        return [(c.name, code) for c in self.children.values() if (code := c.process.poll()) is not None]

    def running(self) -> list[str]:
        """The nodes still running."""
        return [c.name for c in self.children.values() if c.process.poll() is None]

    def pid(self, name: str) -> int:
        return self.children[name].process.pid

    def restarts(self) -> dict[str, int]:
        """How often each respawned node was started again."""
        return {c.name: c.restarts for c in self.children.values() if c.restarts}

    def log_tail(self, name: str, lines: int = 3) -> str:
        """The last lines a node wrote to its log ('' when its output went to the terminal)."""
        log = self.children[name].log
        if log is None or not log.exists():
            return ''
        text = log.read_text(errors='replace').strip().splitlines()
        return '\n'.join(text[-lines:])

    def wait(self, name: str, timeout_s: float) -> bool:
        """Wait up to ``timeout_s`` for the node ``name`` to end by itself; True if it did."""
        try:
            self.children[name].process.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            return False
        return True

    def stop(self, bound_s: float = STOP_BOUND_S) -> list[str]:
        """SIGTERM every running node's group, wait up to ``bound_s``, SIGKILL what is left; the killed nodes."""
        for child in self.children.values():
            if child.process.poll() is None:
                with contextlib.suppress(OSError):
                    leave_background(child.process.pid)  # a recorder on idle time must get the CPU to close its bag
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(child.process.pid, signal.SIGTERM)
        end = time.monotonic() + bound_s
        for child in self.children.values():
            with contextlib.suppress(subprocess.TimeoutExpired):
                child.process.wait(timeout=max(0.0, end - time.monotonic()))
        killed = []
        for child in self.children.values():
            if child.process.poll() is None:  # (a node that ended was reaped: its PID may be another's now)
                killed.append(child.name)
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(child.process.pid, signal.SIGKILL)  # the group: whatever the node started goes too
                child.process.wait()
        return killed

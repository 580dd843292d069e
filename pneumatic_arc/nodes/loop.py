"""A node process's life: ``rclpy.init``, the spin loop, signals, start errors, a clean exit.

What the loop asks of a node is written as :class:`typing.Protocol`\\ s (:class:`Clocked`,
:class:`BackendWaiter`, :class:`Stoppable`, :class:`Starting`, :class:`Finishing`), so mypy checks the nodes
that offer them.
"""

from __future__ import annotations

import itertools
import signal
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from plant_sim.param_spec import ParameterError
from pneumatic_arc.nodes.parameters import check_declared, names_of
from pneumatic_arc.nodes.rclpy_compat import RCLError
from pneumatic_arc.nodes.runtime import Runtime
from pneumatic_arc.realtime import leave_background
from pneumatic_arc.rig.bridge.backend import RigError

if TYPE_CHECKING:
    from pneumatic_arc.nodes.intra_process import IntraProcess

@runtime_checkable
class Clocked(Protocol):
    """A node with a wall-clock loop of its own (the bridge): the spin loop sleeps to its next deadline."""

    wake_loop: Callable[[], None]
    """Set by :func:`spin`: a callback that moved the node's deadline earlier calls it, ending the round."""

    def next_deadline(self) -> float:
        """Monotonic time [s] of the next thing the node must do."""
        ...

    def on_deadline(self) -> None:
        """Do what is due at the deadline."""
        ...


@runtime_checkable
class BackendWaiter(Protocol):
    """A node whose backend blocks on a socket: the loop blocks there while the node has nothing left to do."""

    def should_wait(self) -> bool:
        """True when the loop should block in :meth:`wait_backend` rather than in the executor."""
        ...

    def wait_backend(self, until_s: float) -> None:
        """Block until a sample or the monotonic time ``until_s``; publish what came."""
        ...


@runtime_checkable
class Stoppable(Protocol):
    """A node that ends its work in an orderly way when its process is told to stop (a signal):
    the bridge answers with the safe state until the rig shows it, the recorder takes the bridge's
    last messages. :func:`spin` calls :meth:`request_stop` once and spins on until the node is
    ``finished`` or :data:`STOP_GRACE_S` has passed."""

    finished: bool

    def request_stop(self) -> None:
        """Begin the orderly stop."""
        ...


@runtime_checkable
class HasRuntime(Protocol):
    """A node with a process set-up and statistics (:class:`~pneumatic_arc.nodes.runtime.Runtime`)."""

    runtime: Runtime


@runtime_checkable
class Starting(Protocol):
    """A node whose start has effects outside the process (the bridge opens its rig, the recorder its
    bag): it is built first, which declares and checks its parameters, and started only once every
    node of the process has been built and the parameters given to them checked
    (:func:`pneumatic_arc.nodes.parameters.check_declared`)."""

    def start(self) -> None:
        """Open what the node works on; a user's mistake is a start error (one sentence, exit 2)."""
        ...


@runtime_checkable
class Finishing(Protocol):
    """A node that ends its process by itself (the bridge, the recorder), with an exit status."""

    finished: bool
    exit_status: int

    def close(self) -> None:
        """Release what the node holds (the rig, the bag); called on every clean exit."""
        ...


STOP_GRACE_S = 0.6
"""After a stop signal, how long :func:`spin` keeps spinning for the nodes' orderly stop (:class:`Stoppable`)."""
HARD_EXIT_S = 3.0
"""After a stop signal, a process still running this long is ended by SIGALRM's default action: a
callback that hangs cannot keep a node alive once its session is gone."""
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT)
"""The signals a node stops on, as it does on Ctrl-C (SIGKILL cannot be caught: the session's
children get SIGTERM from the kernel when it dies, :mod:`pneumatic_arc.experiment.supervisor`)."""


def spin(nodes: Sequence[Node], stop: dict[str, bool], until: Callable[[], bool],
         intra: IntraProcess | None = None) -> None:
    """Spin every node on one EventsExecutor until ``until()``, or until the nodes have stopped after
    ``stop['now']`` (each :class:`Stoppable` node is asked to :meth:`~Stoppable.request_stop` and
    given up to :data:`STOP_GRACE_S` to be ``finished``).

    A node with a wall-clock loop (the bridge in real time) has ``next_deadline()`` (monotonic
    seconds) and ``on_deadline()``: the executor handles callbacks as they come up to the earliest
    deadline (``spin_once`` with the time left as timeout), and never busy-waits. The deadline is
    worked out once per round, not after every callback, and ``until()`` and ``stop`` are looked
    at between rounds, at most 0.1 s apart: a callback costs one trip through this loop, about a
    dozen a period composed (docs/explanation/realtime.md). A callback that moves its node's
    deadline earlier calls the node's ``wake_loop()`` (set here), which ends the round. A bridge
    whose backend blocks on a socket has ``should_wait()`` and ``wait_backend()``: while it has
    nothing of the period left to do, the loop runs what is ready in the executor and then blocks
    in the socket, so the next sample is published by this thread the moment it is there (a
    receiving thread of its own would first have to win the interpreter from this one).
    ``spin_until_future_complete`` would handle a round in one call, but it leaks 24-32 bytes a
    call in this rclpy (1.9 MiB a minute at 1 kHz in a soak, measured), so it is not used.
    ``intra`` (an :class:`~pneumatic_arc.nodes.intra_process.IntraProcess`, composed) has the
    callbacks it queued run before anything waits, a budget of them between two turns of the
    executor (a lockstep session would otherwise run to its end without one).
    """
    from rclpy.experimental import EventsExecutor

    executor = EventsExecutor()
    for each in nodes:
        executor.add_node(each)
    woken = [False]

    def wake_loop() -> None:
        woken[0] = True

    clocked = [n for n in nodes if isinstance(n, Clocked)]
    for n in clocked:
        n.wake_loop = wake_loop
    waiter = next((n for n in nodes if isinstance(n, BackendWaiter)), None)
    stoppable = [n for n in nodes if isinstance(n, Stoppable)]
    stop_by: float | None = None
    composed = len(nodes) > 1
    spun = False
    """The executor ran since the waiter last blocked (alone in its process, that is enough)."""
    monotonic = time.monotonic
    while not until():
        if stop['now']:
            if stop_by is None:  # the first look after the signal: each node begins its orderly stop
                stop_by = monotonic() + STOP_GRACE_S
                for node in stoppable:
                    node.request_stop()
            if monotonic() > stop_by or all(node.finished for node in stoppable):
                return
        deadline = monotonic() + 0.1
        for n in clocked:
            deadline = min(deadline, n.next_deadline())
        while not woken[0] and (timeout := deadline - monotonic()) > 0.0:
            if intra is not None and intra.pending:
                intra.drain()
                if intra.pending:  # the budget ran out: the executor's turn (else the branches below give it)
                    executor.spin_once(timeout_sec=0.0)
                spun = True
            elif waiter is None or not waiter.should_wait():
                executor.spin_once(timeout_sec=timeout)
                spun = True
            else:
                if composed or not spun:
                    # what is ready runs first: composed, the recorder's turn at the period's commands; alone,
                    # where no command came through the executor since the last sample (a deactivated bridge,
                    # a graph that does not answer), its services, timers and the commands it drops (spun only
                    # every 10 ms, their queue outgrew the executor)
                    executor.spin_once(timeout_sec=0.0)
                spun = False
                waiter.wait_backend(deadline)
        woken[0] = False
        now = monotonic()
        for n in clocked:
            if now >= n.next_deadline():
                n.on_deadline()


def stop_on_signals() -> dict[str, bool]:
    """Each of :data:`STOP_SIGNALS` sets the returned flag ``now``: every node stops the same way, in
    order (:func:`spin`). Before the process spins (``spinning`` still False: the node is being built)
    there is nothing to stop in order, and the signal raises KeyboardInterrupt instead. The first signal
    also arms a hard exit :data:`HARD_EXIT_S` later (SIGALRM, default action)."""
    stop = {'now': False, 'spinning': False}

    def on_signal(_sig: int, _frame: object) -> None:
        if not stop['now']:
            signal.signal(signal.SIGALRM, signal.SIG_DFL)
            signal.setitimer(signal.ITIMER_REAL, HARD_EXIT_S)
            leave_background()  # a process on idle time must get the CPU for its orderly stop
        stop['now'] = True
        if not stop['spinning']:
            raise KeyboardInterrupt

    for sig in STOP_SIGNALS:
        signal.signal(sig, on_signal)
    return stop


def start_error(exc: Exception) -> int:
    """A user's mistake at start-up (a bad parameter, a scenario file): one sentence, exit 2."""
    prog = Path(sys.argv[0]).name
    text = str(exc).removeprefix(f'{prog}: ')  # a message that names the node already names the program
    print(f'{prog}: error: {text}', file=sys.stderr)
    return 2


def init(args: list[str]) -> int:
    """``rclpy.init``; ROS arguments rcl cannot parse (``-p name:=`` with no value) are a start error:
    returns 2 after saying so, 0 when initialised."""
    for flag, rule in itertools.pairwise(args):
        if flag in ('-p', '--param') and rule.endswith(':='):
            return start_error(ValueError(f'{flag} {rule} gives {rule[:-2]} no value; write {rule}VALUE '
                                          f"(an empty string is {rule}'')"))
    try:
        rclpy.init(args=args)
    except RCLError as exc:
        said = str(exc).split(', at ')[0].removeprefix('failed to initialize rcl: ')
        return start_error(ValueError(f'the ROS arguments are refused: {said}'))
    return 0


def run_node(factory: Callable[[], Node], args: list[str] | None = None) -> int:
    """rclpy.init, build the node, check what it was given, start it, set the process up, spin until
    shutdown, clean exit.

    A parameter the node does not declare is a start error (:func:`check_declared`); a
    :class:`Starting` node is started after that check. A node with a :class:`Runtime` gets its
    process set up and writes its statistics at the end; a :class:`Finishing` node runs until it
    is ``finished`` (or stopped by a signal), is closed, and its ``exit_status`` is the process's."""
    if init(sys.argv if args is None else args):
        return 2
    stop = stop_on_signals()
    node = None
    status = 0
    try:
        node = factory()
        check_declared([names_of(node)], node.get_name(), node.get_logger())
        if isinstance(node, Starting):
            node.start()
        runtime = node.runtime if isinstance(node, HasRuntime) else None
        if runtime is not None:
            runtime.apply()
        finishing = node if isinstance(node, Finishing) else None
        stop['spinning'] = True
        spin([node], stop, lambda: finishing is not None and finishing.finished)
        if finishing is not None:
            finishing.close()
        if runtime is not None:
            runtime.write_stats()
        status = finishing.exit_status if finishing is not None else 0
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ParameterError, ValueError, RigError) as exc:
        status = start_error(exc)
    finally:
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return status



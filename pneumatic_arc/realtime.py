"""A process's real-time set-up (ROS 2 real-time guidance) and its CPU cost per control period.

What :func:`set_up` can do, each optional and each reported, never fatal where the system
refuses it (an unprivileged user gets a one-line warning and the default scheduler):

- SCHED_FIFO at ``priority`` for the calling thread (the loop); DDS threads created before stay
  at the normal policy, so a loop that sleeps to its deadlines never starves them;
- ``mlockall(MCL_CURRENT | MCL_FUTURE)``, so no page fault lands in a period;
- ``gc.freeze()`` after start-up and a high threshold for the youngest generation, so a
  collection pause is rare and short (the loop allocates few objects a period);
- CPU affinity;
- the loop thread's timer slack (``prctl(PR_SET_TIMERSLACK)``): how much later than asked the
  kernel may end its timed waits, 50 µs by default on Linux for a thread of the normal policy
  (SCHED_FIFO has none). A loop that sleeps to its deadlines (the bridge's executor) wakes up to
  that much late; 1 µs by default here;
- SCHED_IDLE for every thread of the process (``background``): it then runs only on CPU time
  that no thread of the normal or a real-time policy wants, so its work never delays a period's.
  A real-time session runs its recorder so (docs/explanation/realtime.md); Linux keeps the
  policy per thread, so every thread that exists is set, and threads started later inherit it.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import gc
import os
import time
from dataclasses import dataclass, field

import numpy as np

MCL_CURRENT = 1
MCL_FUTURE = 2
PR_SET_TIMERSLACK = 29
PR_GET_TIMERSLACK = 30
GC_THRESHOLD = 100_000
"""Generation-0 threshold in the loop (CPython's default is 700)."""


@dataclass(frozen=True)
class RealtimeRequest:
    """What a node asks of the system (ROS parameters of every node)."""

    priority: int = 0
    """SCHED_FIFO priority 1-98 for the loop thread; 0 keeps the default scheduler."""
    lock_memory: bool = False
    freeze_gc: bool = True
    cpus: tuple[int, ...] = ()
    """CPU affinity; empty keeps every CPU."""
    background: bool = False
    """SCHED_IDLE for every thread (module docstring); excludes ``priority``."""
    timer_slack_ns: int = 1000
    """The loop thread's timer slack [ns] (module docstring); 0 keeps the system's (Linux: 50 000)."""

    def __post_init__(self) -> None:
        if self.background and self.priority:
            msg = 'background (SCHED_IDLE) and realtime_priority (SCHED_FIFO) exclude each other; choose one.'
            raise ValueError(msg)
        if not 0 <= self.priority <= 98:
            msg = f'realtime_priority = {self.priority} is impossible: it must be 0 (off) or 1..98.'
            raise ValueError(msg)
        if self.timer_slack_ns < 0:
            msg = f'timer_slack_ns = {self.timer_slack_ns} is impossible: it must be 0 (the system\'s) or more.'
            raise ValueError(msg)
        online = os.cpu_count() or 1
        bad = [c for c in self.cpus if not 0 <= c < online]
        if bad:
            msg = f'cpu_affinity {list(self.cpus)} names CPUs this machine lacks (it has 0..{online - 1}).'
            raise ValueError(msg)


@dataclass
class RealtimeReport:
    """What the process got, for /diagnostics and the bag."""

    scheduler: str = 'SCHED_OTHER'
    priority: int = 0
    memory_locked: bool = False
    gc_frozen: bool = False
    cpus: tuple[int, ...] = ()
    timer_slack_ns: int = 0
    """The loop thread's timer slack [ns] as the kernel reports it afterwards."""
    refused: list[str] = field(default_factory=list)

    def as_dict(self) -> dict[str, object]:
        """Plain values (JSON, diagnostics)."""
        return {'scheduler': self.scheduler, 'priority': self.priority, 'memory_locked': self.memory_locked,
                'gc_frozen': self.gc_frozen, 'cpus': list(self.cpus), 'timer_slack_ns': self.timer_slack_ns,
                'refused': list(self.refused)}


def set_up(request: RealtimeRequest) -> RealtimeReport:
    """Apply ``request`` to this process (see the module docstring); what is refused is listed."""
    report = RealtimeReport(cpus=tuple(sorted(os.sched_getaffinity(0))))
    if request.cpus:
        try:
            os.sched_setaffinity(0, set(request.cpus))
            report.cpus = tuple(sorted(os.sched_getaffinity(0)))
        except OSError as exc:
            report.refused.append(f'cpu affinity {list(request.cpus)}: {exc.strerror}')
    libc = _libc()
    if request.timer_slack_ns and libc.prctl(PR_SET_TIMERSLACK, request.timer_slack_ns, 0, 0, 0) != 0:
        report.refused.append(f'timer slack {request.timer_slack_ns} ns: {os.strerror(ctypes.get_errno())}')
    report.timer_slack_ns = timer_slack_ns()
    if request.lock_memory:
        if libc.mlockall(MCL_CURRENT | MCL_FUTURE) == 0:
            report.memory_locked = True
        else:
            report.refused.append(f'mlockall: {os.strerror(ctypes.get_errno())}')
    if request.background:
        try:
            for tid in os.listdir('/proc/self/task'):
                os.sched_setscheduler(int(tid), os.SCHED_IDLE, os.sched_param(0))
            report.scheduler = 'SCHED_IDLE'
        except OSError as exc:
            report.refused.append(f'SCHED_IDLE: {exc.strerror}')
    if request.priority:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(request.priority))
            report.scheduler, report.priority = 'SCHED_FIFO', request.priority
        except (OSError, PermissionError) as exc:
            report.refused.append(f'SCHED_FIFO priority {request.priority}: {exc.strerror}')
    if request.freeze_gc:
        gc.collect()
        gc.freeze()
        gc.set_threshold(GC_THRESHOLD, 50, 100)
        report.gc_frozen = True
    return report


def leave_background(pid: int | None = None) -> int:
    """Every SCHED_IDLE thread of process ``pid`` (default: this one) back to the normal policy; how many.

    A process on idle time that is told to stop must get the CPU to do it (the recorder closing its
    bag while the rest of a loaded machine runs): the session lifts it before it signals a node
    (:mod:`pneumatic_arc.experiment.supervisor`), and a node lifts itself when a signal reaches it.
    """
    moved = 0
    for tid in os.listdir(f'/proc/{pid or "self"}/task'):
        try:
            if os.sched_getscheduler(int(tid)) == os.SCHED_IDLE:
                os.sched_setscheduler(int(tid), os.SCHED_OTHER, os.sched_param(0))
                moved += 1
        except OSError:  # a thread that ended meanwhile, or one not ours to change
            continue
    return moved


def timer_slack_ns() -> int:
    """The calling thread's timer slack [ns] (``prctl(PR_GET_TIMERSLACK)``)."""
    return int(_libc().prctl(PR_GET_TIMERSLACK, 0, 0, 0, 0))


def _libc() -> ctypes.CDLL:
    return ctypes.CDLL(ctypes.util.find_library('c') or 'libc.so.6', use_errno=True)


class CpuMeter:
    """CPU time of this process per control period in steady state (start-up excluded).

    ``tick(k)`` is called once per handled period k; the meter starts at ``warmup`` periods and
    reads the clock every ``every`` periods after (the process CPU clock sums every thread, a
    system call of a few µs), so ``ms_per_period`` covers warm-up to the last reading.
    """

    def __init__(self, warmup: int = 500, every: int = 50) -> None:
        self.warmup = warmup
        self.every = every
        self._first: tuple[int, float] | None = None
        self._last: tuple[int, float] | None = None

    def tick(self, k: int) -> None:
        """One period handled."""
        if k < self.warmup or (self._first is not None and k % self.every):
            return
        reading = (k, time.process_time())
        if self._first is None:
            self._first = reading
        self._last = reading

    @property
    def ms_per_period(self) -> float | None:
        """Process CPU [ms] per period between warm-up and the last period, None before two readings."""
        if self._first is None or self._last is None or self._last[0] <= self._first[0]:
            return None
        return (self._last[1] - self._first[1]) / (self._last[0] - self._first[0]) * 1e3

    @property
    def periods(self) -> int:
        """Periods the figure covers."""
        if self._first is None or self._last is None:
            return 0
        return self._last[0] - self._first[0]


class LatencyHistogram:
    """Latencies in 10 µs bins up to 1 s (and an overflow bin): constant memory over any run length."""

    BIN_S = 1e-5
    BINS = 100_000

    def __init__(self) -> None:
        self.counts = np.zeros(self.BINS + 1, dtype=np.int64)
        self.total = 0

    def add(self, seconds: float) -> None:
        """Count one latency."""
        self.counts[min(int(seconds / self.BIN_S), self.BINS)] += 1
        self.total += 1

    def percentile_ms(self, q: float) -> float | None:
        """The q-th percentile [ms] (upper edge of its bin), None before any sample."""
        if not self.total:
            return None
        index = int(np.searchsorted(np.cumsum(self.counts), q / 100.0 * self.total))
        return (index + 1) * self.BIN_S * 1e3

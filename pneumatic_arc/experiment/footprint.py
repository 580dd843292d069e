"""What a run of a scenario holds as it runs, checked against what this machine has free before it starts.

What grows with a run's periods, per control period (measured with ``python bench/footprint.py``,
docs/reference/bounds.md, and rounded up):

- the in-process runner (simulate, tune, sweep) keeps its whole time series, one row of
  :data:`~pneumatic_arc.experiment.closed_loop.COLUMNS` a period, hands a copy of each column
  out, and draws the sensor noise and the motion's voltages for the whole run beforehand:
  :data:`RUNNER_BYTES_PER_PERIOD`; with ``--out`` the time series also goes to a CSV file,
  :data:`CSV_BYTES_PER_PERIOD` on disk;
- a session's recorder keeps the bag's chunk index (:data:`RECORDER_BYTES_PER_PERIOD`) and its bag
  grows by :data:`BAG_BYTES_PER_PERIOD` on disk; ``experiment`` then reads the bag back to evaluate
  it (:data:`BAG_READ_BYTES_PER_PERIOD`, after the recorder has gone);
- the other nodes and the rig target hold nothing per period.

:func:`check` refuses a run that would need more than :data:`USABLE_SHARE` of the memory free now
(or of the disk space where it writes), with the size it would need, before any of it starts: a
day at 1 kHz in process is 55.3 GB, more than most machines have free, and without this check it
ran until numpy could not allocate the table, or filled the machine first.
"""

from __future__ import annotations

import os
import resource
import shutil
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from pneumatic_arc.bounds import format_bytes
from pneumatic_arc.experiment.closed_loop import COLUMNS
from pneumatic_arc.experiment.scenario import Scenario, ScenarioError

FLOAT_BYTES = 8
RUNNER_BYTES_PER_PERIOD = FLOAT_BYTES * (2 * len(COLUMNS) + 5 + 3)
"""The runner's table and the columns it hands out, five noise draws, the motion's time, its integer
step and valve A's voltage: 640 B (measured: 601 B a period, tracemalloc's peak over a run)."""
CSV_BYTES_PER_PERIOD = len(COLUMNS) * 16
"""A row of the time series CSV: every column at most 15 characters ('%.9g') and a comma."""
RECORDER_BYTES_PER_PERIOD = 16
"""The recorder's share of the bag's chunk index (measured: 6-9 B a period)."""
BAG_BYTES_PER_PERIOD = 1024
"""A session's bag on disk (measured: 819 B a period at 1 kHz, four messages a period and the batches, the
estimates with chamber A's and the carriage's; ``make footprint``)."""
BAG_READ_BYTES_PER_PERIOD = 2560
"""Reading a bag back into columns: its raw messages, then the arrays (measured: 2159 B a period)."""
USABLE_SHARE = 0.9
"""The share of the free memory (or disk space) a run may plan to take: the rest stays for the system."""


class FootprintError(ScenarioError):
    """A scenario whose run would not fit in the memory (or the disk space) free now; the message
    names the file, the size the run needs and what is free."""


@dataclass(frozen=True)
class Need:
    """What a run of one scenario needs per period: memory [B] and disk [B] at ``disk_at``."""

    what: str
    """Who holds it, for the message: 'simulate', 'the session's evaluation of its bag'."""
    memory_per_period: float
    disk_per_period: float = 0.0
    disk_at: Path | None = None
    copies: int = 1
    """Runs held at once (worker processes that each run the scenario)."""


def _first_line_value(path: Path, key: str) -> int | None:
    """The number after ``key`` in a /proc or /sys file (kB to bytes where it says kB), None if absent."""
    try:
        for line in path.read_text().splitlines():
            if line.startswith(key):
                parts = line[len(key):].split()
                return int(parts[0]) * (1024 if parts[1:] == ['kB'] else 1)
    except (OSError, ValueError, IndexError):
        return None
    return None


def _cgroup_room_bytes() -> int | None:
    """memory.max - memory.current of this process's cgroup (v2), None without a limit."""
    try:
        line = Path('/proc/self/cgroup').read_text().splitlines()[0]
    except (OSError, IndexError):
        return None
    group = Path('/sys/fs/cgroup') / line.partition('::')[2].lstrip('/')
    try:
        limit = (group / 'memory.max').read_text().strip()
        used = int((group / 'memory.current').read_text())
    except (OSError, ValueError):
        return None
    return None if limit == 'max' else max(0, int(limit) - used)


def _rlimit_room_bytes() -> int | None:
    """What RLIMIT_AS and RLIMIT_DATA leave this process (VmSize, VmData against them), None without either."""
    rooms = []
    for limit, key in ((resource.RLIMIT_AS, 'VmSize:'), (resource.RLIMIT_DATA, 'VmData:')):
        soft, _ = resource.getrlimit(limit)
        used = _first_line_value(Path('/proc/self/status'), key)
        if soft != resource.RLIM_INFINITY and used is not None:
            rooms.append(max(0, soft - used))
    return min(rooms) if rooms else None


def free_memory_bytes() -> int:
    """What this process may still take: MemAvailable (/proc/meminfo), bounded by its cgroup's
    memory.max and its RLIMIT_AS and RLIMIT_DATA."""
    available = _first_line_value(Path('/proc/meminfo'), 'MemAvailable:')
    if available is None:
        available = os.sysconf('SC_AVPHYS_PAGES') * os.sysconf('SC_PAGE_SIZE')
    return min(r for r in (available, _cgroup_room_bytes(), _rlimit_room_bytes()) if r is not None)


def free_disk_bytes(path: Path) -> int:
    """Free space of the file system that ``path`` (or its nearest existing parent) is on."""
    where = path.absolute()
    while not where.exists() and where != where.parent:
        where = where.parent
    return shutil.disk_usage(where).free


def _sizes(scenario: Scenario) -> str:
    periods = f'{scenario.steps:_}'.replace('_', ' ')
    return f'{periods} periods: {scenario.duration_s:g} s at {scenario.control_rate_hz:g} Hz'



def _seconds(duration_s: float) -> str:
    return f'{duration_s:.0f}' if duration_s >= 10 else f'{duration_s:.3g}'


def check(scenario: Scenario, *needs: Need) -> None:
    """Refuse ``scenario`` (:class:`FootprintError`) if what ``needs`` say its run holds does not fit
    :data:`USABLE_SHARE` of the memory free now, or of the disk space where it writes."""
    memory = max((n.memory_per_period * n.copies for n in needs), default=0.0) * scenario.steps
    if memory:
        free = free_memory_bytes()
        if memory > USABLE_SHARE * free:
            who = max(needs, key=lambda n: n.memory_per_period * n.copies)
            copies = f' in each of {who.copies} worker processes' if who.copies > 1 else ''
            fits = USABLE_SHARE * free / (who.memory_per_period * who.copies * scenario.control_rate_hz)
            msg = (f'{scenario.path}: {who.what} would hold {format_bytes(memory)} in memory '
                   f'({_sizes(scenario)}, {who.memory_per_period:g} B a period{copies}), more than '
                   f'{USABLE_SHARE:.0%} of the {format_bytes(free)} free now: shorten duration (at most '
                   f'{_seconds(fits)} s fit at this rate) or lower control_rate.')
            raise FootprintError(msg)
    for need in needs:
        if need.disk_at is None or not need.disk_per_period:
            continue
        disk = need.disk_per_period * scenario.steps
        free = free_disk_bytes(need.disk_at)
        if disk > USABLE_SHARE * free:
            fits = USABLE_SHARE * free / (need.disk_per_period * scenario.control_rate_hz)
            msg = (f'{scenario.path}: {need.what} would write {format_bytes(disk)} to {need.disk_at} '
                   f'({_sizes(scenario)}, {need.disk_per_period:g} B a period), more than {USABLE_SHARE:.0%} '
                   f'of the {format_bytes(free)} free there: shorten duration (at most {_seconds(fits)} s fit at '
                   'this rate), lower control_rate or write elsewhere.')
            raise FootprintError(msg)


def runner_need(what: str, *, copies: int = 1, out: Path | None = None) -> Need:
    """The in-process runner's :class:`Need` (``out``: the directory its CSV goes to)."""
    return Need(what, RUNNER_BYTES_PER_PERIOD, CSV_BYTES_PER_PERIOD if out is not None else 0.0, out, copies)


def check_runs(scenarios: Sequence[Scenario], what: str, *, copies: int) -> None:
    """:func:`check` of the longest of ``scenarios`` run by ``copies`` processes at once (tune, sweep;
    0: none here, on a remote cluster)."""
    if scenarios and copies > 0:
        longest = max(scenarios, key=lambda sc: sc.steps)
        check(longest, runner_need(what, copies=copies))


def recorder_need(bag: Path) -> Need:
    """The recorder's :class:`Need`: the bag's chunk index in memory, the bag on the disk it goes to."""
    return Need('the recorder', RECORDER_BYTES_PER_PERIOD, BAG_BYTES_PER_PERIOD, bag.parent)


def session_needs(bag: Path) -> tuple[Need, Need]:
    """A session's :class:`Need`: the recorder's, then ``experiment`` reading the bag back (the larger
    of the two in memory: the recorder has gone when the bag is read)."""
    return recorder_need(bag), Need("the session's evaluation of its bag", BAG_READ_BYTES_PER_PERIOD)


"""The bridge's session with a rig, ROS-free: what ``plant_node`` decides, with the node's middleware left out.

:class:`Bridge` takes readings from a backend, both valves' commands from the graph and the time,
and says what goes out: the sample to publish (through :class:`BridgeOutput`, the node's side),
the command pair to the rig through the guards (the software end positions, each chamber's
over-pressure interlock), the safe state when the graph's commands are stale, deactivated or
stopping, and when the session is finished. It keeps the command pairs
(:class:`~pneumatic_arc.rig.bridge.command_pairs.CommandPairs`), the guards
(:class:`~pneumatic_arc.rig.bridge.guards.Guards`), the period counts
(:class:`~pneumatic_arc.rig.bridge.period_counts.PeriodCounts`) and the stage timing
(:class:`~pneumatic_arc.rig.bridge.timing.BridgeTiming`). What a backend can do is read from its
class (:attr:`~pneumatic_arc.rig.bridge.backend.Backend.waits`,
:attr:`~pneumatic_arc.rig.bridge.backend.Backend.samples_at_deadlines`,
:attr:`~pneumatic_arc.rig.bridge.backend.Backend.rig_ends_session`), never from its name.

Its times (monotonic [s]) are in :class:`BridgeTimes`, each named for the event it marks. The
caller holds one lock around every call (the backend's own thread calls in too).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

from pneumatic_arc.experiment.scenario import Scenario
from pneumatic_arc.rig.bridge.backend import Backend, LinkSetup, Reading, TargetInfo
from pneumatic_arc.rig.bridge.command_pairs import CommandPairs
from pneumatic_arc.rig.bridge.guards import Guards
from pneumatic_arc.rig.bridge.params import BridgeParams
from pneumatic_arc.rig.bridge.period_counts import PeriodCounts
from pneumatic_arc.rig.bridge.registry import load
from pneumatic_arc.rig.bridge.summary import finished_line
from pneumatic_arc.rig.bridge.timing import BridgeTiming
from pneumatic_arc.rig.link.protocol import STATUS_OVERRUN, STATUS_SAFE_STATE

LATE_POLL_S = 2e-4
"""A backend that waits, real time, commands late: the socket is looked at this often for the next sample."""
FINAL_GRACE_S = 0.5
"""A rig that ends the session itself has this long after the last period's command to send its account."""
HOUSEKEEPING_S = 0.05
"""Start-up, re-sends and the end of a session are looked at this often."""


class BridgeOutput(Protocol):
    """What the bridge hands the node: the node turns each into messages and publishes them."""

    def sample(self, reading: Reading, status: int, stamp_ns: int) -> None:
        """The newest sample, with the bridge's status bits, stamped ``stamp_ns`` (session time)."""

    def resend(self) -> None:
        """The newest sample again (a subscriber that matched late)."""

    def info(self, stats: dict[str, Any] | None) -> None:
        """rig/info: the rig's identity and limits; at the end, the session's statistics."""

    def log(self, level: str, text: str, *, in_loop: bool = False) -> None:
        """A line for the node's log; ``in_loop``: written where a period's work is done (not before the sample)."""

    def graph_connected(self) -> bool:
        """Whether the graph is there to answer (subscribers, publishers, the recorder if waited for)."""

    def housekeeping(self) -> None:
        """Called every :data:`HOUSEKEEPING_S` before the bridge looks at the session: the node's own checks."""

    def statistics(self) -> dict[str, Any]:
        """The node's own figures, for the session's statistics (its publications of /clock)."""


@dataclass
class BridgeTimes:
    """The bridge's times, monotonic [s], each named for what it marks."""

    published_at: float = 0.0
    """The newest sample was (re-)published."""
    session_started_at: float = 0.0
    """The session's periods began: the graph connected; real time, again at the first answer (the rig's clock
    runs from it)."""
    finished_at: float = 0.0
    commanded_at: float = 0.0
    """The newest command pair came (stale after ``command_timeout_s``)."""
    housekeeping_due: float = 0.0
    first_answer_look: float = 0.0
    """Real time, a rig with samples at deadlines, before the first answer: when to take the commands next."""
    sample_due: float = math.inf
    """Real time, a backend that waits: when the next sample should be there."""
    looked_at: float = 0.0
    """The loop last looked for a sample."""
    last_step_answered_at: float | None = None
    """A rig that ends the session itself: the last step was answered (its account is due within FINAL_GRACE_S)."""


class Bridge:
    """One bridge: its parameters, the scenario, the backend class, and the session's state."""

    def __init__(self, params: BridgeParams, scenario: Scenario, out: BridgeOutput) -> None:
        self.params = params
        self.scenario = scenario
        self.out = out
        self.backend_class = load(params.backend)
        self.backend_class.check(params)
        self.setup = LinkSetup(params.mode, scenario.period_s, params.command_timeout_s, params.safe_voltage_v)
        self.realtime = params.mode == 'realtime'
        self.takes_commands_at_deadlines = self.realtime and self.backend_class.samples_at_deadlines
        """Real time with a rig whose samples fall due at deadlines it knows: the commands are taken there."""
        self.period_ns = round(1e9 / scenario.control_rate_hz)
        self.steps = scenario.steps
        self.backend: Backend | None = None
        self.info: TargetInfo | None = None
        self.active = False
        self.started = False
        self.k = -1
        self.finished = False
        self.stopping = False
        """Asked to stop (:meth:`request_stop`): every sample is answered with the safe state until one shows it."""
        self.safe_from = -1
        """Stopping: the first sample answered with the safe state (a later sample shows the rig held it)."""
        self.ending = False
        """The bridge has ended the session (:meth:`end`) and waits for the rig's account of it."""
        self.failure: str | None = None
        self.exit_status = 0
        self.guards = Guards(params, scenario, lambda level, text: self.out.log(level, text, in_loop=True))
        """The position guard and both chambers' interlocks, judged by the newest sample."""
        self.pairs = CommandPairs()
        """Both valves' commands by sample; ``pairs.answered`` is the newest sample answered."""
        self.fresh = False
        """Real time: a command pair came since the last sample."""
        self.counts = PeriodCounts(self.period_ns)
        self.timing = BridgeTiming()
        """Real time: where the bridge's part of each period goes (rig/bridge/timing.py)."""
        self.times = BridgeTimes(commanded_at=time.monotonic(), housekeeping_due=time.monotonic())
        self.link_stats: dict[str, Any] | None = None
        self.diagnose_now = False
        """An ERROR /diagnostics must carry at once (a venting episode began, the link is lost)."""
        self.progress = ''
        """The progress line of the sample just read, for the node to log after its publication."""
        self.wake: Callable[[], None] = lambda: None
        """Set by the node: the next deadline moved earlier (the spin loop must not sleep past it)."""
        self._status = 0


    # --- the lifecycle -----------------------------------------------------------------------
    def configure(self, notify: Callable[[], None]) -> None:
        """Open the backend and handshake with the rig (raises RigError, OSError)."""
        backend = self.backend_class.create(self.params, self.scenario)
        self.info = backend.open(self.setup)
        if self.info.periods and self.info.periods != self.steps:
            self.out.log('warning', f'the rig runs {self.info.periods} periods, the scenario {self.steps}')
            self.steps = self.info.periods
        backend.notify = notify
        self.backend = backend
        self.out.info(None)
        self.out.log('info', f'rig configured: {self.info.identity} ({self.params.backend}, {self.params.mode})')

    def activate(self) -> None:
        self.active = True
        self.times.commanded_at = time.monotonic()

    def deactivate(self) -> None:
        """The safe state: lockstep answers the waiting sample with it (one safe-state period), real time says it."""
        self.active = False
        if not self.realtime and 0 <= self.pairs.answered < self.k:
            self.answer_safe(self.k)
        else:
            self.write_safe()

    def release(self) -> Backend | None:
        """Detach the backend (both valves to the safe state first) for the caller to close outside its lock."""
        backend, self.backend = self.backend, None
        self.write_safe(backend=backend)
        return backend

    def closed(self, backend: Backend | None) -> None:
        """The released backend is closed: its link statistics are the session's, however it ended."""
        if backend is not None and self.link_stats is None:
            self.link_stats = dataclasses.asdict(backend.link)

    # --- samples in -----------------------------------------------------------------------------
    def pump(self) -> None:
        """Publish every sample the backend has; notice the end or a lost link."""
        backend = self.backend
        if backend is None:
            return
        while (reading := backend.read()) is not None:
            self.on_reading(reading)
        if backend.failure is not None and not self.finished:
            # nothing more to the rig but the end of the session (BYE, at close): a command now would answer a
            # sample answered already; the sentence says what keeps the valves safe
            self.failure = backend.failure
            self.out.log('error', f'{backend.failure}; ending the session')
            self.exit_status = 1
            self.diagnose_now = True  # ERROR: the rig link is lost
            self.finish()
        elif backend.finished and not self.finished:
            self.finish()

    def on_reading(self, r: Reading) -> None:
        """A sample: the counts, the safe state for stale commands (real time), then its publication."""
        if r.index >= self.steps or self.ending:
            # past the session's length (a rig that runs until BYE), or the session is ending: not published
            if r.index >= self.steps and not self.ending and self.pairs.answered >= 0:
                self.last_step_behind()  # an overrun (R4) or the link skipped the last step's sample: it never comes
            return
        skipped = r.index - self.k - 1
        if self.k >= 0:
            self.counts.sample(skipped)
        self.guards.measure(r)
        if self.realtime and self.pairs.answered >= 0:  # the rig's clock runs
            if not self.fresh:  # no new command since the last sample: the rig holds the old
                self.counts.missed(r.index, 1 + max(skipped, 0))
            self.fresh = False
            if not self.active or time.monotonic() - self.times.commanded_at > self.params.command_timeout_s:
                self.write_safe(r.index)  # never hold a stale command: both valves to the safe state until they return
                self.counts.safe_periods += 1 + max(skipped, 0)
                if self.stopping and self.safe_from < 0:
                    self.safe_from = r.index
        self.k = r.index
        if r.received_s is not None:
            self.timing.received(r.index, r.received_s, r.arrived_s)
            self.times.sample_due = r.received_s + self.period_ns * 1e-9
        status = self._status | r.status | (STATUS_OVERRUN if skipped > 0 and self.pairs.answered >= 0 else 0)
        self._status = 0
        self.pairs.published(r.index, time.time_ns())  # wall clock, as the middleware stamps what it receives
        tenth = max(1, self.steps // 10)
        if r.index and r.index % tenth < 1 + max(skipped, 0):
            self.progress = f'step {r.index}/{self.steps} ({r.index / self.steps:.0%})'
        self.out.sample(r, status, r.index * self.period_ns)
        self.times.published_at = time.monotonic()
        if self.stopping and 0 <= self.safe_from < r.index:
            self.end()  # this sample reports the safe state held over the period before it: the last one

    # --- commands out ------------------------------------------------------------------------
    def command(self, valve: str, stamp_ns: int, voltage_v: float, received_ns: int) -> None:
        """Valve ``valve``'s command stamped ``stamp_ns``; the pair goes to the rig once both are in."""
        k = stamp_ns // self.period_ns
        pair = self.pairs.put(valve, k, voltage_v, received_ns)
        if pair is not None and self.active and not self.finished:
            self.times.commanded_at = now = time.monotonic()
            self.fresh = True
            self.timing.commanded(k, now)
            self.write(k, *pair)

    def write(self, k: int, u_a: float, u_b: float, *, safe: bool = False) -> None:
        """Both voltages answering sample k, through the guards; then publish what the rig has."""
        if self.backend is None:
            return
        if self.pairs.answered < 0 and self.realtime:
            self.times.session_started_at = time.monotonic()  # the rig's clock runs from the first answer
            self.wake()  # the first deadline is now set: the spin loop must not sleep past it
        self.pairs.answer(k)
        self.backend.write(k, *self._guarded(u_a, u_b, safe=safe), safe=safe)
        self.timing.sent(k, time.monotonic())
        self.pump()
        if k >= self.steps - 1 and not safe:
            self.last_step_behind()

    def last_step_behind(self) -> None:
        """The session's last step is answered, or a sample past it came (B8): end the session."""
        if self.finished:
            return
        if self.info is not None and self.info.periods == 0:
            self.end()  # a rig that runs until BYE: the bridge ends the session and takes the rig's account
        elif not self.backend_class.rig_ends_session:
            self.finish()
        elif self.times.last_step_answered_at is None:
            # the rig ends the session itself (its statistics, then BYE); wait a moment for it
            self.times.last_step_answered_at = time.monotonic()

    def write_safe(self, k: int | None = None, backend: Backend | None = None) -> None:
        """Both valves to the safe state (through the interlocks), answering sample k (default: the last)."""
        backend = backend if backend is not None else self.backend
        if backend is not None and self.pairs.answered >= 0:
            self._status |= STATUS_SAFE_STATE
            safe = self.params.safe_voltage_v
            backend.write(self.k if k is None else k, *self._guarded(safe, safe, safe=True), safe=True)

    def answer_safe(self, k: int) -> None:
        """Lockstep: answer the waiting sample k with the safe state. The rig holds it over the period, the
        next sample shows it, and the period counts as one in the safe state (``safe_state_periods``)."""
        self.write_safe(k)
        self.pairs.answer(k)
        self.counts.safe_periods += 1
        self.pump()

    def _guarded(self, u_a: float, u_b: float, *, safe: bool) -> tuple[float, float]:
        """Both commands through the guards (:mod:`pneumatic_arc.rig.bridge.guards`); their bits go in the next
        sample."""
        u_a, u_b, bits, began = self.guards.apply(u_a, u_b, safe=safe)
        self._status |= bits
        if began:
            self.diagnose_now = True  # ERROR on /diagnostics at once, however short the episode
        return u_a, u_b

    # --- the end -----------------------------------------------------------------------------
    def request_stop(self) -> None:
        """Both valves to the safe state, and finish once a sample shows the rig held it, so the session's last
        samples (and its bag) carry the safe state. Lockstep answers the waiting sample with it; real time
        answers each new sample with it, as a deactivated bridge does. A rig that never got a command
        finishes at once."""
        if self.finished or self.stopping:
            return
        self.stopping = True
        self.out.log('info', 'stopping: both valves to the safe state')
        if self.backend is None or not self.started or self.pairs.answered < 0:
            self.finish()
            return
        self.active = False
        if not self.realtime and self.k > self.pairs.answered:
            self.safe_from = self.k
            self.answer_safe(self.k)

    def end(self) -> None:
        """End the session from the bridge's side: the backend's BYE, then :meth:`finish` once the rig has
        given its account (``backend.finished``, seen by :meth:`pump`)."""
        if self.ending or self.finished:
            return
        self.ending = True
        if self.backend is None:
            self.finish()
            return
        self.backend.end()
        if self.backend.finished:
            self.finish()

    def finish(self) -> None:
        if self.finished:
            return
        self.finished = True
        self.times.finished_at = time.monotonic()
        if self.backend is not None:
            self.link_stats = dataclasses.asdict(self.backend.link)
        stats = self.stats()
        self.out.log('info', finished_line(stats))  # the whole statistics: the stats file and rig/info
        self.out.info(stats)  # the rig is released by the node, once it has let go of its lock

    # --- the loop: start-up, re-sends, a simulator's clock -------------------------------------
    def next_deadline(self) -> float:
        """Monotonic time of the next thing the loop must do (the spin loop sleeps until then)."""
        backend = self.backend
        due = backend.next_due() if backend is not None else math.inf
        if self.pairs.answered < 0 and self.started and self.takes_commands_at_deadlines:
            # the rig's clock runs from the first answer, which no callback announces: look each period
            due = self.times.first_answer_look
        if backend is not None and backend.waits and self.active and 0 <= self.pairs.answered < self.k:
            # real time, the commands not in yet: block in the executor until the next sample is due,
            # then look at the socket every LATE_POLL_S (the executor may still hold the graph's work)
            due = max(self.times.sample_due, self.times.looked_at + LATE_POLL_S)
        return min(due, self.times.housekeeping_due)

    def should_wait(self) -> bool:
        """True when the loop should block in the backend (:meth:`wait`) rather than in its executor: the
        newest sample is answered (or the bridge is deactivated: it answers each sample with the safe state
        itself), so the graph has nothing of this period left to do, and the sample that comes next is
        published the moment it is there, by the loop's own thread. A safe-state answer to stale commands
        does not count: the late commands must still be taken, or the bridge would never leave the safe
        state."""
        backend = self.backend
        return (backend is not None and backend.waits and self.started and not self.finished
                and (self.pairs.answered >= self.k or not self.active))

    def on_deadline(self) -> None:
        """Start-up and re-sends (every HOUSEKEEPING_S), and whatever sample the backend has due."""
        if self.finished:
            self.times.housekeeping_due = math.inf
            return
        self.pump()
        now = self.times.looked_at = time.monotonic()
        self.times.first_answer_look = now + self.period_ns * 1e-9
        if now < self.times.housekeeping_due:
            return
        self.times.housekeeping_due = now + HOUSEKEEPING_S
        self.out.housekeeping()
        if self.backend is None or not self.active:
            return
        answered_at = self.times.last_step_answered_at
        if answered_at is not None and now - answered_at > FINAL_GRACE_S:
            self.out.log('warning', f'no end of session from the rig within {FINAL_GRACE_S} s of the last command')
            self.finish()
            return
        if not self.started:
            if self.out.graph_connected():
                self._start()
            return
        if self.times.published_at and now - self.times.published_at > self.params.resend_timeout_s and (
                not self.realtime or self.pairs.answered < 0):
            # lockstep, or real time before the rig's clock runs: a subscriber that matched late gets it again
            self.counts.resends += 1
            self.out.resend()
            self.times.published_at = time.monotonic()

    def _start(self) -> None:
        """The graph is connected: the rig may sample (sample 0 comes next)."""
        assert self.backend is not None
        self.started = True
        self.times.session_started_at = self.times.commanded_at = time.monotonic()
        self.out.log('info', f'graph connected, running {self.steps} steps in {self.params.mode} mode')
        self.backend.start()
        self.pump()

    # --- health and statistics ---------------------------------------------------------------
    def health(self) -> tuple[int, str, dict[str, str]]:
        """(level, message, values) for /diagnostics: 0 OK, 1 WARN, 2 ERROR."""
        values = {'step': str(max(self.k, 0)), 'steps': str(self.steps),
                  **{k: str(v) for k, v in self.counts.as_dict().items() if k != 'missing_by_second'},
                  **{k: str(v) for k, v in self.guards.counts().items()}, 'backend': self.params.backend,
                  'rig': self.info.identity if self.info else 'not configured'}
        if self.backend is not None:
            values.update({k: str(v) for k, v in dataclasses.asdict(self.backend.link).items() if k != 'extra'})
        if self.failure is not None:
            return 2, self.failure, values
        if (guarded := self.guards.health()) is not None:
            return *guarded, values
        if self.started and not self.finished and time.monotonic() - self.times.commanded_at > max(
                self.params.command_timeout_s, 0.0 if self.realtime else self.params.resend_timeout_s):
            safe = ', valves in the safe state' if self.realtime else ''
            return 1, 'valve commands stale' + safe, values
        return 0, 'ok', values

    def stats(self) -> dict[str, Any]:
        """The session's statistics (the stats file, rig/info at the end, the bag's ``rig`` metadata)."""
        # the wall time of the periods run: none before the graph connected (a bridge stopped while waiting)
        end = time.monotonic() if not self.finished else self.times.finished_at
        wall = end - self.times.session_started_at if self.started else 0.0
        sim = max(self.k + 1, 0) * self.period_ns * 1e-9
        stats: dict[str, Any] = {
            'mode': self.params.mode, 'backend': self.params.backend, 'steps': self.steps, 'wall_time_s': wall,
            'real_time_factor': sim / wall if wall > 0 else None,
            **self.counts.as_dict(),
            **self.guards.counts(),
            'latency_p50_ms': self.pairs.latencies.percentile_ms(50.0),
            'latency_p99_ms': self.pairs.latencies.percentile_ms(99.0),
            'rig': self.info.as_dict() if self.info else None, 'failure': self.failure, 'stopped': self.stopping,
            **self.out.statistics()}
        if self.link_stats is not None:
            stats['link'] = self.link_stats
        if (timing := self.timing.as_dict()) is not None:
            stats['bridge_timing'] = timing
        return stats

"""The checker's main session: started, its samples answered as a bridge does, with the datagrams
each check needs sent in between (:class:`Run`), and what it recorded for the judgement.

A :class:`Run` keeps every sample as it came (the first copy of each index and the copies after),
every datagram of another kind, and every command the checker sent with whether the document
makes it valid (C1-C4, as the checker tracks the target's newest valid command) or stale.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

from pneumatic_arc.rig.check.checker import CLOSING_S, COPIES, COPY_SPACING_S, Checker
from pneumatic_arc.rig.check.probe import Got
from pneumatic_arc.rig.link import protocol as p

SILENT_S = 1.0
"""A started target that sends nothing for this long has stopped: the run ends."""
TRIAL_HOLD = 1
"""Real time: samples left unanswered after a COMMAND the target must not take (it would show in each)."""
ANSWER_WINDOW_S = 0.05
"""An answer to a trial's datagram comes within this long (the target answers what it receives at once)."""


@dataclass
class Sent:
    """A COMMAND the checker sent: when, what it answered, its voltages and flag, valid by the document or not."""

    at: float
    answers: int
    valve_a_v: float
    valve_b_v: float
    safe: bool
    valid: bool


@dataclass
class Trial:
    """A datagram the target must drop or not act on, sent while sample ``index`` was the newest."""

    name: str
    what: str
    index: int
    command: int | None = None
    """The sample a COMMAND in it answered, whose application would show (None: nothing would)."""
    safe_flag: bool = False
    taken: bool = False
    """Lockstep: a sample came at once after it (the target moved on it)."""
    sent_at: float = 0.0


class Run:
    """One started session of the checker."""

    def __init__(self, checker: Checker, session: int, welcome: p.Welcome) -> None:
        self.checker = checker
        self.probe = checker.probe
        self.options = checker.options
        self.session = session
        self.welcome = welcome
        self.lockstep = checker.mode == 'lockstep'
        self.period_ns = welcome.period_ns
        self.safe = checker.options.safe_voltage_v
        self.samples: dict[int, Got] = {}
        self.copies: dict[int, list[Got]] = {}
        self.newest = -1
        self.events: list[Got] = []
        """Every datagram of the run that is not a SAMPLE of its session."""
        self.closing: list[Got] = []
        self.ended: p.Bye | None = None
        self.failure = ''
        self.sent: list[Sent] = []
        self.newest_valid = -1
        self.bad = 0
        """Datagrams sent in the session that fail F1-F9 at the target (N6)."""
        self.trials: list[Trial] = []
        self.windows: dict[str, tuple[int, int]] = {}
        """The sample indices each phase ran over (first, last)."""
        self.bye_sent_at = 0.0
        self.start_again_at = 0.0
        self._heard_at = time.monotonic()

    # --- datagrams in --------------------------------------------------------------------------
    def pump(self, timeout_s: float) -> Got | None:
        """The next sample of a new index within ``timeout_s``; everything else that comes is recorded."""
        end = time.monotonic() + timeout_s
        while not self.over and (remaining := end - time.monotonic()) > 0:
            got = self.probe.receive(remaining)
            if got is None:
                break
            self._heard_at = got.at
            d = got.datagram
            if isinstance(d, p.Sample) and d.session == self.session:
                self.copies.setdefault(d.index, []).append(got)
                if d.index > self.newest:
                    self.samples[d.index] = got
                    self.newest = d.index
                    return got
                continue
            self.events.append(got)
            if d.session == self.session and isinstance(d, (p.Bye, p.Stats)):
                self.closing.append(got)
                if isinstance(d, p.Bye) and self.ended is None:
                    self.ended = d
            elif d.session == self.session and isinstance(d, p.Refuse):
                self.failure = f'REFUSE {int(d.reason)} of the session: "{d.text}"'
        if not self.over and time.monotonic() - self._heard_at > SILENT_S:
            self.failure = f'the target sent nothing for {SILENT_S:g} s'
        return None

    @property
    def over(self) -> bool:
        return self.ended is not None or bool(self.failure)

    def behind(self, answers: int) -> int:
        """The newest sample that had reached the checker's host when it sent the valid command answering
        ``answers`` (``answers`` itself when the checker answered at once): the command can first be the
        period's at the tick after that sample's."""
        sent = self.sent_at(answers)
        return answers if sent is None else max(answers, self.arrived_before(sent))

    def sent_at(self, answers: int) -> float | None:
        """When the checker sent the valid command answering ``answers`` (None: it sent none)."""
        return next((c.at for c in self.sent if c.valid and c.answers == answers), None)

    def arrived_before(self, at: float) -> int:
        """The newest sample that had reached the checker's host by ``at`` (monotonic), -1 for none."""
        return max((i for i, got in self.samples.items() if got.arrived < at), default=-1)

    def sample(self, index: int) -> p.Sample:
        d = self.samples[index].datagram
        assert isinstance(d, p.Sample)
        return d

    # --- datagrams out -------------------------------------------------------------------------
    def command(self, answers: int, valve_a_v: float | None = None, valve_b_v: float | None = None, *,
                safe: bool = False) -> Sent:
        """Send a COMMAND; whether the document makes it valid is the checker's model of C2-C4."""
        u_a = self.safe if valve_a_v is None else valve_a_v
        u_b = self.safe if valve_b_v is None else valve_b_v
        w = self.welcome
        valid = (answers <= self.newest and answers > self.newest_valid
                 and all(w.min_voltage_v <= u <= w.max_voltage_v for u in (u_a, u_b)))
        self.probe.send(p.Command(self.session, answers, u_a, u_b, p.COMMAND_SAFE_STATE if safe else 0))
        sent = Sent(time.monotonic(), answers, u_a, u_b, safe, valid)
        self.sent.append(sent)
        if valid:
            self.newest_valid = answers
        return sent

    def send_bad(self, data: bytes) -> None:
        """A datagram that fails F1-F9 at the target (counted there, N6)."""
        self.probe.send_raw(data)
        self.bad += 1

    @property
    def valid(self) -> int:
        return sum(s.valid for s in self.sent)

    @property
    def stale(self) -> int:
        return sum(not s.valid for s in self.sent)

    # --- driving -------------------------------------------------------------------------------
    def drive(self, each: Callable[[Got], object], *, samples: int = 0, seconds: float = 0.0) -> None:
        """Call ``each`` with every new sample, for ``samples`` samples or ``seconds`` (whichever is given)."""
        limit = seconds if seconds else 5.0 + samples * self.period_ns * 1e-9 * 4
        end = time.monotonic() + limit
        seen = 0
        while not self.over and (remaining := end - time.monotonic()) > 0:
            got = self.pump(min(remaining, 0.25))
            if got is None:
                continue
            each(got)
            seen += 1
            if samples and seen >= samples:
                return

    def answer(self, got: Got) -> None:
        """What a bridge does with a new sample: answer it with the safe voltages."""
        self.command(got.datagram.index)  # type: ignore[union-attr]

    def answered(self, samples: int, name: str = '') -> tuple[int, int]:
        """Answer the next ``samples`` samples; the window of indices they covered (recorded as ``name``)."""
        first = self.newest + 1
        self.drive(self.answer, samples=samples)
        if name:
            self.windows[name] = (first, self.newest)
        return first, self.newest

    def next_sample(self, timeout_s: float = 0.5) -> Got | None:
        """The next new sample, unanswered (lockstep: the waiting one, if it is not answered yet)."""
        if self.lockstep and self.newest > self.newest_valid:
            return self.samples[self.newest]
        end = time.monotonic() + timeout_s
        while not self.over and (remaining := end - time.monotonic()) > 0:
            got = self.pump(remaining)
            if got is not None:
                return got
        return None

    def linger(self, seconds: float) -> list[Got]:
        """Listen ``seconds`` without answering: the new samples that came."""
        end = time.monotonic() + seconds
        new = []
        while not self.over and (remaining := end - time.monotonic()) > 0:
            got = self.pump(remaining)
            if got is not None:
                new.append(got)
        return new

    def trial(self, name: str, what: str, send: Callable[[int], object], *, command: bool = True,
              safe_flag: bool = False) -> Trial | None:
        """A datagram ``send(k)`` built for the newest sample k, which the target must not act on. Real time: the
        next :data:`TRIAL_HOLD` samples are left unanswered too, so a target that took it reports it in more
        than one sample (one may be skipped by an overrun), then the next is answered. Lockstep: the checker
        listens 20 ms for a sample it must not bring, then answers k itself."""
        got = self.next_sample()
        if got is None:
            return None
        k = got.datagram.index  # type: ignore[union-attr]
        trial = Trial(name, what, k, k if command else None, safe_flag, sent_at=time.monotonic())
        self.trials.append(trial)
        send(k)
        if self.lockstep:
            moved = self.linger(0.02)
            trial.taken = bool(moved)
            if not moved:
                self.command(k)
            return trial
        for _ in range(TRIAL_HOLD if command else 0):
            self.next_sample()
        nxt = self.next_sample()
        if nxt is not None:
            self.answer(nxt)
        return trial

    def answers_to(self, trial: Trial) -> list[Got]:
        """What came of its session or of session 0 (a version refusal) after the trial's datagram, until the
        next trial (at most :data:`ANSWER_WINDOW_S`)."""
        later = [t.sent_at for t in self.trials if t.sent_at > trial.sent_at]
        until = min([trial.sent_at + ANSWER_WINDOW_S, *later])
        return [g for g in self.events
                if trial.sent_at <= g.arrived < until and g.datagram.session in (self.session, 0)]

    # --- the end -------------------------------------------------------------------------------
    def rate_per_s(self) -> float:
        """Samples a second: the period's (real time), or as fast as they came in the run (lockstep)."""
        if not self.lockstep:
            return 1e9 / self.period_ns
        first, last = self.windows.get('next', (0, self.newest))
        if last > first and first in self.samples and last in self.samples:
            return max((last - first) / max(self.samples[last].at - self.samples[first].at, 1e-6), 1.0)
        return 100.0

    def bye(self) -> None:
        """B8: BYE 1, three copies 10 ms apart while the target has not ended the session; then its closing."""
        for copy in range(COPIES):
            if self.ended is not None:
                break
            self.probe.send(p.Bye(self.session, p.ByeReason.STOPPED))
            self.bye_sent_at = self.bye_sent_at or time.monotonic()
            end = time.monotonic() + COPY_SPACING_S
            while self.ended is None and not self.failure and (remaining := end - time.monotonic()) > 0:
                self.pump(remaining)
            del copy
        end = time.monotonic() + CLOSING_S
        while self.ended is None and not self.failure and (remaining := end - time.monotonic()) > 0:
            self.pump(remaining)
        self.collect_closing()

    def collect_closing(self) -> None:
        """After the target's first BYE: the rest of its STATS and BYE copies (X3)."""
        end = time.monotonic() + CLOSING_S
        while sum(isinstance(g.datagram, p.Bye) for g in self.closing) < COPIES and (
                remaining := end - time.monotonic()) > 0:
            got = self.probe.receive(remaining)
            if got is None:
                break
            if got.datagram.session == self.session and isinstance(got.datagram, (p.Stats, p.Bye)):
                self.closing.append(got)
            elif isinstance(got.datagram, p.Sample) and got.datagram.session == self.session:
                self.copies.setdefault(got.datagram.index, []).append(got)
                if got.datagram.index > self.newest:
                    self.samples[got.datagram.index] = got
                    self.newest = got.datagram.index
            else:
                self.events.append(got)

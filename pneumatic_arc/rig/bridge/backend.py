"""What a rig backend does for the bridge node: I/O only.

The bridge (``plant_node``) keeps what is the same for every rig: topics, timing statistics,
the safe state on stale commands, the guards (over-pressure, end positions), /diagnostics. A backend only

- ``open``: reaches the rig and agrees the period and the watchdog (configure);
- ``start``: lets the rig sample (activate);
- ``read``: hands over the next sample, if one has come (never blocks);
- ``write``: sends both valve voltages answering a sample, or the safe state;
- ``end``: ends the session from the bridge's side and collects the rig's own account of it;
- ``close``: ends the session and releases the rig (cleanup).

How the node learns that a sample is there, one of three ways:

- a backend with a file descriptor to block on (a socket) sets ``waits`` and blocks in ``wait``,
  which the node's loop calls when it has nothing else to do: one thread, no hand-over;
- one whose samples arrive on a driver's own thread (a DAQ card's callback) calls ``notify`` from
  that thread; the node then reads under its lock;
- one whose next sample is due at a known time (a simulator in real time) says so with ``next_due``.

docs/rig_backends.md shows a DAQ-card skeleton.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from pneumatic_arc.experiment.scenario import Scenario
    from pneumatic_arc.rig.bridge.params import BridgeParams


class RigError(RuntimeError):
    """The rig cannot be reached or refused the session (the message says why and what to do)."""


@dataclass(frozen=True)
class LinkSetup:
    """What the bridge asks of the rig."""

    mode: str
    """'lockstep' (one period per command: simulators only) or 'realtime' (the rig's clock)."""
    period_s: float
    watchdog_s: float
    """The rig puts both valves in the safe state by itself when no valid command came for this long."""
    safe_voltage_v: float

    def __post_init__(self) -> None:
        if self.mode not in ('lockstep', 'realtime'):
            msg = f"mode must be 'lockstep' or 'realtime', not {self.mode!r}"
            raise ValueError(msg)
        if not (0.0 < self.period_s <= 1.0):
            msg = f'period_s = {self.period_s} must be in (0, 1] s'
            raise ValueError(msg)
        if not (self.period_s <= self.watchdog_s <= 1.0):
            msg = f'watchdog_s = {self.watchdog_s} must be at least one period ({self.period_s} s) and at most 1 s'
            raise ValueError(msg)


@dataclass(frozen=True)
class TargetInfo:
    """Who the rig is and what it allows, as its handshake reported."""

    identity: str
    period_s: float
    watchdog_s: float
    periods: int
    """Periods the rig runs the session for (0: until the bridge ends it)."""
    min_voltage_v: float
    max_voltage_v: float
    max_pressure_pa: float | None
    """The rig's own hard limit on a chamber [Pa abs]; None: it has none (the bridge's interlock is all;
    the protocol's WELCOME says 0)."""
    has_truth: bool = False

    def as_dict(self) -> dict[str, Any]:
        """For bag metadata and statistics."""
        return {'identity': self.identity, 'period_s': self.period_s, 'watchdog_s': self.watchdog_s,
                'periods': self.periods, 'min_voltage_v': self.min_voltage_v, 'max_voltage_v': self.max_voltage_v,
                'max_pressure_pa': self.max_pressure_pa}


@dataclass(frozen=True)
class Reading:
    """One sample of the rig: every sensor at sample ``index`` (absolute pressures, SI)."""

    index: int
    time_ns: int
    pressure_a_pa: float
    pressure_b_pa: float
    supply_pressure_pa: float
    position_m: float
    velocity_m_per_s: float
    status: int = 0
    """STATUS_* bits of :mod:`pneumatic_arc.rig.link.protocol` the rig set (safe state, watchdog, overrun ...)."""
    valve_a_applied_v: float = math.nan
    valve_b_applied_v: float = math.nan
    """The voltages the rig applied over the period that ended at this sample [V]; NaN: none yet."""
    truth: Any = None
    """A simulator's true state (``plant_sim.PlantTruth``); None for a real rig."""
    received_s: float | None = None
    """When the backend had it (monotonic clock [s]) where it came over a link; a simulator in real time:
    the sample's due time (its deadline); None in lockstep in the process."""
    arrived_s: float | None = None
    """When it reached the host (monotonic clock [s]: a socket's kernel timestamp), where known."""


@dataclass
class LinkStats:
    """What the bridge saw of the link."""

    samples: int = 0
    stale_samples: int = 0
    """Duplicated, reordered or late samples dropped (an index not newer than the last)."""
    lost_samples: int = 0
    """Indices skipped: lost on the link, or periods the rig ran late."""
    superseded_samples: int = 0
    """Samples a newer one replaced before the node took them (the node was late)."""
    bad_datagrams: int = 0
    commands_sent: int = 0
    command_resends: int = 0
    extra: dict[str, Any] = field(default_factory=dict)


class Backend(ABC):
    """The rig as the bridge sees it (see the module docstring).

    A backend is a plug-in: an entry point of the group ``pneumatic_arc.rig_backends`` names its class
    (:mod:`pneumatic_arc.rig.bridge.registry`), the bridge builds it with :meth:`create` at configure
    and reads what it can do from its class attributes (:attr:`waits`, :attr:`samples_at_deadlines`,
    :attr:`rig_ends_session`)."""

    notify: Callable[[], None] | None = None
    """Set by the node: called from the backend's own thread when a sample has arrived."""
    waits = False
    """True: the node's loop blocks in :meth:`wait` for the next sample when it has nothing else to do (a
    socket); its /diagnostics then go out once a sample is answered, not on the node's timer."""
    samples_at_deadlines = False
    """True: in real time its samples fall due at times it knows (:meth:`next_due`, a simulator in the
    bridge's process), and the node takes the commands at those deadlines instead of on their arrival."""
    rig_ends_session = False
    """True: the rig ends a session of N periods itself and the backend sets :attr:`finished` once it has
    (``udp``: the target's BYE); the bridge gives it 0.5 s after answering the last step. False: the
    session is over once the last step is answered."""
    finished = False
    """The rig ended the session (its periods are done)."""
    failure: str | None = None
    """Set when the link is lost for good (the rig restarted, went silent): one sentence."""

    def __init__(self) -> None:
        self.link = LinkStats()

    @classmethod
    def check(cls, params: BridgeParams) -> None:
        """Refuse, when the node starts, parameters this backend cannot use: a ValueError of one sentence that
        names the parameter (``udp``: a ``rig_address`` that is no IPv4 address)."""
        del params

    @classmethod
    def create(cls, params: BridgeParams, scenario: Scenario) -> Backend:
        """The backend for a session of ``scenario`` (configure); the bridge then calls :meth:`open`. The
        default takes no arguments; a backend that needs the parameters (``rig_address`` for where the rig
        is) or the scenario overrides this."""
        del params, scenario
        return cls()

    @abstractmethod
    def open(self, setup: LinkSetup) -> TargetInfo:
        """Reach the rig and agree the session; raises :class:`RigError`."""

    @abstractmethod
    def start(self) -> None:
        """Let the rig sample: the first :meth:`read` after it returns sample 0."""

    @abstractmethod
    def read(self) -> Reading | None:
        """The next sample, if one is there; never blocks."""

    def wait(self, until_s: float) -> None:
        """Block until a sample may be there, or until the monotonic time ``until_s`` (backends that ``waits``)."""
        del until_s

    def next_due(self) -> float:
        """Monotonic time at which :meth:`read` will have a sample without a notify (inf: none)."""
        return math.inf

    @abstractmethod
    def write(self, index: int, valve_a_v: float, valve_b_v: float, *, safe: bool = False) -> None:
        """Both valve voltages answering sample ``index``; ``safe``: this is the safe state."""

    def end(self) -> None:
        """End the session from the bridge's side (its last step answered, or a stop): ``finished`` once the rig
        has given its account of the session (at once for a rig that has none to give)."""
        self.finished = True

    @abstractmethod
    def close(self) -> None:
        """End the session (the rig keeps its valves in the safe state) and release the rig."""

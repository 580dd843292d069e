"""What ``rig-check`` is asked to do (its command line), validated: one sentence naming the option."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

from pneumatic_arc.rig.link.limits import VALVE_CLOSED_CENTRE_V, VALVE_MAX_V, VALVE_MIN_V

MODES = ('auto', 'realtime', 'lockstep')


class CheckError(ValueError):
    """An option ``rig-check`` cannot use (the message names it and says what to give)."""


def parse_valve_range(text: str) -> tuple[float, float]:
    """``--valve-range LO:HI`` [V]: two finite voltages, LO < HI, within the valves' 0..10 V."""
    lo_text, sep, hi_text = text.partition(':')
    try:
        lo, hi = float(lo_text), float(hi_text)
    except ValueError:
        lo = hi = math.nan
    if not sep or not (math.isfinite(lo) and math.isfinite(hi)) or not VALVE_MIN_V <= lo < hi <= VALVE_MAX_V:
        msg = (f'--valve-range {text!r} is not LO:HI, two voltages with {VALVE_MIN_V:g} <= LO < HI <= '
               f'{VALVE_MAX_V:g} V (for example 4.5:5.5).')
        raise CheckError(msg)
    return lo, hi


@dataclass(frozen=True)
class CheckOptions:
    """The target, what the checker asks of it, and how far it may go."""

    address: tuple[str, int]
    mode: str = 'auto'
    """The mode to check: 'auto' checks real time where the target runs it, else lockstep."""
    period_ns: int = 1_000_000
    watchdog_ms: int = 50
    safe_voltage_v: float = VALVE_CLOSED_CENTRE_V
    valve_range: tuple[float, float] | None = None
    """Voltages the checker may command besides the safe voltage; None: the safe voltage only."""
    timing_s: float = 10.0
    end_wait_s: float = 20.0
    """A session of N periods is run to its end (R6) when that takes at most this long."""
    session_timeout_s: float = 0.0
    """How long to wait for the target to end a silent session (S6); 0: not checked."""
    restart: Callable[[], None] | None = field(default=None, compare=False)
    """Restarts the target (S4 restart); None: not checked."""

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise CheckError(f"--mode must be one of {', '.join(MODES)}, not {self.mode!r}.")
        if not 10_000 <= self.period_ns <= 1_000_000_000:
            raise CheckError(f'--period-ns {self.period_ns} is outside 10000..1000000000 ns (100 kHz..1 Hz).')
        if not 1 <= self.watchdog_ms <= 1000 or self.watchdog_ms * 1_000_000 < self.period_ns:
            raise CheckError(f'--watchdog-ms {self.watchdog_ms} must be within 1..1000 ms and at least one period '
                             f'({self.period_ns} ns).')
        if not VALVE_MIN_V <= self.safe_voltage_v <= VALVE_MAX_V:
            raise CheckError(f'--safe-voltage {self.safe_voltage_v:g} V is outside the valves\' '
                             f'{VALVE_MIN_V:g}..{VALVE_MAX_V:g} V.')
        for name, value, lo in (('--timing-s', self.timing_s, 0.5), ('--end-wait-s', self.end_wait_s, 0.0),
                                ('--session-timeout-s', self.session_timeout_s, 0.0)):
            if not (math.isfinite(value) and lo <= value <= 3600.0):
                raise CheckError(f'{name} {value:g} must be within {lo:g}..3600 s.')
        if 0.0 < self.session_timeout_s < 2.0:
            raise CheckError(f'--session-timeout-s {self.session_timeout_s:g} is below the 2 s a target may take '
                             '(docs/reference/rig_sessions.md S6): give at least 2, or 0 to skip the check.')

    @property
    def period_s(self) -> float:
        return self.period_ns * 1e-9

    @property
    def watchdog_s(self) -> float:
        return self.watchdog_ms * 1e-3

    @property
    def target(self) -> str:
        return f'udp://{self.address[0]}:{self.address[1]}'

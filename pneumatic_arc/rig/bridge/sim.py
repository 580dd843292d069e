"""The simulated rig: the plant of a scenario behind the backend interface (``backend:=sim``).

:class:`SimBackend` drives the simulator the reference target serves too
(:class:`~pneumatic_arc.rig.target.simulator.SimRig`), in the bridge's own process.
"""

from __future__ import annotations

import math
import time

from pneumatic_arc.experiment.scenario import Scenario
from pneumatic_arc.rig.bridge.backend import Backend, LinkSetup, Reading, TargetInfo
from pneumatic_arc.rig.bridge.params import BridgeParams
from pneumatic_arc.rig.link.protocol import STATUS_OVERRUN, STATUS_SAFE_STATE
from pneumatic_arc.rig.target.simulator import SimRig

NANOSECONDS = 1_000_000_000


class SimBackend(Backend):
    """The simulator in the bridge's own process.

    lockstep: a write integrates one period and makes the next sample ready. realtime: the
    simulator keeps the wall clock from the first command on (sample 0 waits for the whole graph
    to answer once); at each period's deadline it integrates the newest command, or every period
    that really passed when the node was late (an overrun).
    """

    samples_at_deadlines = True

    def __init__(self, scenario: Scenario, seed: int = -1) -> None:
        super().__init__()
        self.rig = SimRig(scenario, seed)
        self.mode = 'lockstep'
        self.safe_voltage_v = 5.0
        self._pending: Reading | None = None
        self._held = (0.0, 5.0)
        self._safe = False
        self._t0: float | None = None

    @classmethod
    def create(cls, params: BridgeParams, scenario: Scenario) -> SimBackend:
        return cls(scenario, params.seed)

    def open(self, setup: LinkSetup) -> TargetInfo:
        self.mode = setup.mode
        self.safe_voltage_v = setup.safe_voltage_v
        self._held = (setup.safe_voltage_v, setup.safe_voltage_v)
        return TargetInfo('plant_sim in-process', self.rig.period_s, setup.watchdog_s, self.rig.periods,
                          0.0, 10.0, None, has_truth=True)

    def start(self) -> None:
        self._pending = self.rig.sample()

    def read(self) -> Reading | None:
        if self._pending is not None:
            reading, self._pending = self._pending, None
            return reading
        if self._t0 is None or self.finished:
            return None
        now = time.monotonic()
        if now < self._due_s(self.rig.index + 1):
            return None
        # whole periods that have really passed since the last sample (not past the end): >1 is an overrun
        k = self.rig.index
        periods = min(max(1, int((now - self._t0) / self.rig.period_s) - k), self.rig.periods - k)
        self.rig.hold(*self._held, periods)
        if self.rig.index >= self.rig.periods:
            self.finished = True
            return None
        # received at its due time: the bridge's timing then splits the deadline -> rig/sample out (its wake-up)
        return self.rig.sample((STATUS_OVERRUN if periods > 1 else 0) | (STATUS_SAFE_STATE if self._safe else 0),
                               due_s=self._due_s(self.rig.index))

    def next_due(self) -> float:
        if self._t0 is None or self.finished:
            return math.inf
        return self._due_s(self.rig.index + 1)

    def _due_s(self, index: int) -> float:
        """When sample ``index`` is due on the monotonic clock [s] (the clock runs from the first answer)."""
        assert self._t0 is not None
        return self._t0 + index * self.rig.period_s

    def write(self, index: int, valve_a_v: float, valve_b_v: float, *, safe: bool = False) -> None:
        self.link.commands_sent += 1
        if self.mode == 'lockstep':
            if index != self.rig.index or self.finished:
                return  # a repeated answer to a sample already integrated
            self.rig.hold(valve_a_v, valve_b_v)
            if self.rig.index >= self.rig.periods:
                self.finished = True
            else:
                self._pending = self.rig.sample()
            return
        self._held, self._safe = (valve_a_v, valve_b_v), safe
        if self._t0 is None:
            # the clock starts at the first answer: sample 1 is due now
            self._t0 = time.monotonic() - self.rig.period_s

    def close(self) -> None:
        self.finished = True

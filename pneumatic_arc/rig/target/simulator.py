"""The simulated rig: the plant of a scenario as a rig sees it (sample the sensors, hold two voltages
for whole periods). The reference target serves one behind the rig protocol; the bridge's in-process
``sim`` backend drives one directly.
"""

from __future__ import annotations

import math

from plant_sim import Plant
from pneumatic_arc.experiment.scenario import Scenario
from pneumatic_arc.rig.bridge.backend import Reading

NANOSECONDS = 1_000_000_000


class SimRig:
    """The scenario's plant, started at the reference's first pressure, seeded as asked (-1: the scenario's)."""

    def __init__(self, scenario: Scenario, seed: int = -1) -> None:
        p_d0, _ = scenario.reference().sample(0.0)
        self.plant = Plant(scenario.plant, seed=scenario.seed if seed < 0 else seed, initial_pressure_b_pa=p_d0)
        # load the compiled period, sensors and truth now, not in the first real-time period: a throwaway plant
        spare = Plant(scenario.plant, seed=0, initial_pressure_b_pa=p_d0)
        spare.step(0.0, 5.0, scenario.period_s)
        spare.measure()
        spare.truth()
        self.period_s = scenario.period_s
        self.period_ns = round(NANOSECONDS * scenario.period_s)
        self.periods = scenario.steps
        self.index = 0
        self.applied_v = (math.nan, math.nan)
        """The voltages held over the last period (NaN before the first)."""

    def sample(self, status: int = 0, due_s: float | None = None) -> Reading:
        """Sample every sensor now (draws the sensor noise), with the true state beside it; ``due_s``: the
        sample's instant on the host's monotonic clock, where the rig keeps the wall clock (real time)."""
        m = self.plant.measure()
        return Reading(self.index, self.index * self.period_ns, m.pressure_a_pa, m.pressure_b_pa,
                       m.supply_pressure_pa, m.position_m, m.velocity_m_per_s, status, *self.applied_v,
                       truth=self.plant.truth(), received_s=due_s)

    def hold(self, valve_a_v: float, valve_b_v: float, periods: int = 1) -> None:
        """Hold both voltages for ``periods`` periods."""
        for _ in range(periods):
            self.plant.step(valve_a_v, valve_b_v, self.period_s)
        self.index += periods
        self.applied_v = (valve_a_v, valve_b_v)

"""The reference target's own settings: the command line of ``pneumatic-arc rig-target``."""

from __future__ import annotations

from dataclasses import dataclass

from plant_sim.param_spec import ParameterError, param, validate
from pneumatic_arc import __version__
from pneumatic_arc.experiment.scenario import Scenario
from pneumatic_arc.rig.link.limits import (
    MODES,
    WATCHDOG_MAX_S,
    check_pressure_limit,
    check_watchdog,
    pressure_limit,
)


@dataclass(frozen=True)
class TargetConfig:
    """The reference target's own settings (the command line of ``pneumatic-arc rig-target``), checked
    by the bridge's rules (:mod:`pneumatic_arc.rig.link.limits`): finite, in range, and, against the
    scenario it serves (:meth:`check_against`), physical."""

    mode: str = param('realtime', unit='', doc='lockstep | realtime')
    watchdog_ms: int = param(50, unit='ms', lo=1, hi=round(WATCHDOG_MAX_S * 1e3),
                             doc='the longest watchdog the target accepts from a HELLO')
    max_pressure_pa: float = pressure_limit(9.0e5, doc="the target's hard limit on either chamber: above it "
                                                       'that valve vents at 0 V')
    session_timeout_s: float = param(10.0, unit='s', lo=2.0, hi=3600.0,
                                     doc='no datagram of the open session from the bridge for this long: the session '
                                         'ends (docs/rig_protocol.md S6, BYE 2)')
    until_bye: bool = param(False, unit='', doc="WELCOME periods 0: run until the bridge's BYE instead of the "
                                                "scenario's periods")
    sessions: int = param(1, unit='', lo=0, hi=2**31 - 1,
                          doc='sessions to serve one after the other before the target exits; 0: until stopped')
    seed: int = param(-1, unit='', lo=-1, hi=2**31 - 1, doc="noise seed; -1: the scenario's")
    identity: str = param(f'pneumatic_arc rig-target {__version__}', unit='', doc='the identity its WELCOME gives')

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            msg = f"rig-target: mode must be 'lockstep' or 'realtime', not {self.mode!r}."
            raise ParameterError(msg)
        validate(self, 'rig-target')

    def check_against(self, scenario: Scenario) -> None:
        """The rules that need the scenario, the bridge's: a watchdog of at least one period, a pressure
        limit the rig's pressure sensor can see."""
        check_watchdog('rig-target: watchdog_ms', self.watchdog_ms * 1e-3, period_s=scenario.period_s, in_ms=True)
        check_pressure_limit('rig-target: max_pressure_pa', self.max_pressure_pa,
                             ambient_pa=scenario.plant.ambient_pressure_pa,
                             sensor_range_pa=scenario.plant.pressure_sensor_range_pa)

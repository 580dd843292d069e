"""The bridge's parameters (``plant_node``): one typed, validated dataclass, one source of defaults.

The node declares every field as a read-only ROS parameter (its range in the descriptor) and reads
them back through :func:`plant_sim.param_spec.with_overrides`, so a bad value given at start-up is
refused by the same rules as here, in one sentence. The session's ``--bridge-param`` checks against
them before any node starts. The safety settings get physical checks: the safe state is the valves'
closed centre unless asked otherwise, the timeouts are positive, each chamber's over-pressure limit is
one the pressure sensor can see (:meth:`BridgeParams.check_against`), the position guard's margin leaves
a stroke to move in (:func:`pneumatic_arc.rig.bridge.position_guard.end_positions`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from plant_sim.param_spec import ParameterError, param, validate
from pneumatic_arc.rig.bridge import registry
from pneumatic_arc.rig.link.limits import (
    MODES,
    VALVE_CLOSED_CENTRE_V,
    VALVE_MAX_V,
    VALVE_MIN_V,
    WATCHDOG_MAX_S,
    check_pressure_limit,
    check_watchdog,
    pressure_limit,
)

POSITION_GUARDS = ('scenario', 'stroke', 'off')
"""Where the position guard's end positions come from (``position_guard``)."""


@dataclass(frozen=True)
class BridgeParams:
    """What ``plant_node`` is asked to do, and how it keeps the rig safe."""

    backend: str = param('sim', unit='', doc='sim (simulator in this process) | udp (an I/O target) | a plug-in '
                                            '(pneumatic-arc rig-check --backends)')
    rig_address: str = param('', unit='', doc='udp: the target, udp://HOST:PORT')
    rig_silence_timeout_s: float = param(1.0, unit='s', lo=0.0, lo_open=True, hi=60.0,
                                         doc='udp: a target silent this long ends the session (ERROR)')
    autostart: bool = param(True, unit='', doc='configure and activate at start-up (false: ros2 lifecycle)')
    mode: str = param('lockstep', unit='', doc='lockstep | realtime')
    seed: int = param(-1, unit='', lo=-1, hi=2**31 - 1, doc="sim: noise seed; -1: the scenario's")
    expected_subscribers: int = param(1, unit='', lo=0, hi=1000,
                                      doc='subscribers of rig/sample to wait for before step 0')
    resend_timeout_s: float = param(0.5, unit='s', lo=0.0, lo_open=True, hi=60.0,
                                    doc='re-publish an unanswered sample after this long')
    wait_for_recorder: bool = param(False, unit='', doc='start only once the recorder reports every topic matched')
    command_timeout_s: float = param(0.05, unit='s', lo=0.0, lo_open=True, hi=WATCHDOG_MAX_S,
                                     doc="commands older than this put both valves in the safe state; the rig's "
                                         'watchdog (at least one period)')
    safe_voltage_v: float = param(VALVE_CLOSED_CENTRE_V, unit='V', lo=VALVE_MIN_V, hi=VALVE_MAX_V,
                                  doc='safe state of both valves (the closed centre)')
    safe_voltage_off_centre: bool = param(False, unit='',
                                          doc="allow a safe_voltage_v other than the valves' closed centre (5 V)")
    max_pressure_a_pa: float = pressure_limit(8.0e5, doc='over-pressure limit: above it valve A vents chamber A')
    max_pressure_b_pa: float = pressure_limit(8.0e5, doc='over-pressure limit: above it valve B vents chamber B')
    overpressure_margin_pa: float = param(20e3, unit='Pa', lo=0.0, hi=1e7,
                                          doc='no charging of a chamber closer than this to its limit')
    position_guard: str = param('scenario', unit='',
                                doc="end positions no command drives the carriage past: scenario (the motion "
                                    "section's min_position_m / max_position_m) | stroke (where it sets none, the "
                                    "stroke's ends minus stroke_margin_m) | off")
    stroke_margin_m: float = param(0.005, unit='m', lo=0.0, hi=1.0,
                                   doc="position_guard stroke: the end positions this far inside the stroke's ends")
    clock_rate_hz: float = param(100.0, unit='Hz', lo=0.0, hi=1e5,
                                 doc='/clock publications per simulated second while a subscriber is matched; 0: none')

    def __post_init__(self) -> None:
        validate(self, 'plant_node')
        if self.backend not in registry.names():
            msg = f'plant_node: backend must be {registry.choices()}, not {self.backend!r}.'
            raise ParameterError(msg)
        if self.mode not in MODES:
            msg = f"plant_node: mode must be 'lockstep' or 'realtime', not {self.mode!r}."
            raise ParameterError(msg)
        if self.safe_voltage_v != VALVE_CLOSED_CENTRE_V and not self.safe_voltage_off_centre:
            msg = (f'plant_node: safe_voltage_v = {self.safe_voltage_v:g} V is not the valves\' closed centre '
                   f'({VALVE_CLOSED_CENTRE_V:g} V), where both paths are shut; set safe_voltage_off_centre:=true '
                   'if your valves are safe elsewhere.')
            raise ParameterError(msg)
        for name in ('max_pressure_a_pa', 'max_pressure_b_pa'):
            if self.overpressure_margin_pa >= getattr(self, name):
                msg = (f'plant_node: overpressure_margin_pa = {self.overpressure_margin_pa:g} Pa must be below '
                       f'{name} = {getattr(self, name):g} Pa.')
                raise ParameterError(msg)
        if self.position_guard not in POSITION_GUARDS:
            msg = f"plant_node: position_guard must be 'scenario', 'stroke' or 'off', not {self.position_guard!r}."
            raise ParameterError(msg)

    def check_against(self, *, period_s: float, control_rate_hz: float, ambient_pa: float,
                      sensor_range_pa: float) -> None:
        """The rules that need the scenario: a watchdog of at least one period, a /clock rate no
        higher than the control rate, both over-pressure limits inside the pressure sensor's range
        (ambient plus its gauge full scale: above that the sensor reads full scale and the limit
        would never be seen)."""
        check_watchdog('plant_node: command_timeout_s', self.command_timeout_s, period_s=period_s)
        if self.clock_rate_hz > control_rate_hz:
            msg = (f'plant_node: clock_rate_hz = {self.clock_rate_hz:g} is impossible: it must be in 0..'
                   f'{control_rate_hz:g} (the control rate).')
            raise ParameterError(msg)
        for name in ('max_pressure_a_pa', 'max_pressure_b_pa'):
            check_pressure_limit(f'plant_node: {name}', getattr(self, name), ambient_pa=ambient_pa,
                                 sensor_range_pa=sensor_range_pa)


FIELDS = tuple(f.name for f in dataclasses.fields(BridgeParams))

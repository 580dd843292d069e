"""The rig's limits that both sides of the link check by one rule: the valves' range and closed
centre, the modes, the longest watchdog, an over-pressure limit a pressure sensor can see.

The bridge's parameters (:mod:`pneumatic_arc.rig.bridge.params`) and the reference target's
settings (:mod:`pneumatic_arc.rig.target`) both build on these, so a value one side refuses the
other refuses in the same words.
"""

from __future__ import annotations

from typing import Any

from plant_sim.param_spec import ParameterError, param

VALVE_MIN_V, VALVE_MAX_V = 0.0, 10.0
"""The proportional valves' command range."""
VALVE_CLOSED_CENTRE_V = 5.0
"""A valve commanded here closes both its paths (seed Fig. 2): the safe state of a rig's valves."""
MODES = ('lockstep', 'realtime')
PRESSURE_LIMIT_MIN_PA, PRESSURE_LIMIT_MAX_PA = 1.2e5, 1e8
"""An over-pressure limit [Pa abs] lies above ambient (a limit below it would vent a chamber at rest)
and far below any pneumatic rating (1000 bar); the rig's pressure sensor bounds it further
(:func:`check_pressure_limit`)."""
WATCHDOG_MAX_S = 1.0
"""The longest watchdog a bridge asks of a rig and a target accepts: a second of valves holding a
stale command is already far beyond what a pressure loop survives."""


def pressure_limit(default: float, doc: str) -> Any:
    """A field for an over-pressure limit [Pa abs], finite and within :data:`PRESSURE_LIMIT_MIN_PA`..
    :data:`PRESSURE_LIMIT_MAX_PA`: the bridge's ``max_pressure_a_pa``, ``max_pressure_b_pa`` and the reference target's
    ``max_pressure_pa`` follow this one rule."""
    return param(default, unit='Pa abs', lo=PRESSURE_LIMIT_MIN_PA, hi=PRESSURE_LIMIT_MAX_PA, doc=doc)


def check_pressure_limit(label: str, limit_pa: float, *, ambient_pa: float, sensor_range_pa: float) -> None:
    """An over-pressure limit must lie below what the pressure sensor can read (ambient plus its gauge
    full scale): above that the sensor reads full scale and the limit would never be seen."""
    top = ambient_pa + sensor_range_pa
    if limit_pa >= top:
        msg = (f'{label} = {limit_pa:g} Pa is at or above what the pressure sensor can read ({top:g} Pa abs: '
               f'ambient plus its {sensor_range_pa:g} Pa full scale); the limit would never be seen.')
        raise ParameterError(msg)


def check_watchdog(label: str, watchdog_s: float, *, period_s: float, in_ms: bool = False) -> None:
    """A watchdog (stale commands put the valves in the safe state) of at least one control period: a
    shorter one trips between any two commands. ``in_ms``: ``label`` is given in ms, not s."""
    if watchdog_s < period_s:
        scale, unit = (1e3, 'ms') if in_ms else (1.0, 's')
        msg = (f'{label} = {watchdog_s * scale:g} {unit} must be at least one period ({period_s * scale:g} {unit}) '
               'of the scenario.')
        raise ParameterError(msg)

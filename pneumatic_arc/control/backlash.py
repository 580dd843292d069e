"""Inverse of the valve spool's hysteresis (backlash), the last stage of both controllers.

A proportional valve's spool has play: with a backlash of width w on the command, the spool
follows y_k = min(max(y_{k-1}, u_k - w/2), u_k + w/2) (the play operator), so near a reversal the
command moves by up to w before the spool moves at all. Held around the closed centre, where a
pressure hold leaves the valve, an integrating controller then hunts in a limit cycle.

The inverse keeps a model y of the spool's position behind the play and the side sigma (+1 or
-1) of the play its command sits on. For the position the controller wants, u_d, it commands

    v <- v + a (u_d - v),                        a = 1 - exp(-T/tau),
    sigma <- -1  if sigma > 0 and v < y - r,
    sigma <- +1  if sigma < 0 and v > y + r,
    u = u_d + sigma w/2,

and y follows the play operator on the command actually sent (so a clamped or safe-state command
keeps the model true). v is what the side is decided on: u_d low-passed with the time constant
tau (``valve_play_decision_time_constant_s``); tau = 0 gives a = 1, v = u_d. With r = 0 and
tau = 0 the play operator maps u back to y = u_d exactly; with r > 0 the spool ignores reversals
of u_d smaller than r and stays within r of it (|y - u_d| <= r, for tau = 0), so the command jumps
by w only at reversals larger than r. Sensor noise reverses u_d nearly every period: r trades that
chatter of the command against the error, and tau lets a smaller r through, because noise that
reverses u_d for a period or two moves v by a fraction a of it, while a reversal that lasts moves
v all the way (the side then changes a few tau late). Both are searched by the tuner for both
controllers; `test_backlash.py` checks the inverse against the simulator's play operator. The
command is clamped to the valve's 0..10 V; w = 0 passes u_d through unchanged (the seed's static
valve). The width is measured on the flow bench (`pneumatic-arc
identify-valve`: the voltage shift between the sweep up and the sweep down at equal flow).
"""

from __future__ import annotations

import math
from typing import Any

from numba import njit

from plant_sim.param_spec import param

FULL_SCALE_V = 10.0


def width_param() -> Any:
    """The dataclass field of a controller's ``valve_hysteresis_v`` (ArcParams and PidParams alike)."""
    return param(0.0, unit='V', lo=0.0, hi=1.0, doc="width of the spool's play, measured by identify-valve: the "
                                                    'command is its inverse (0: sent unchanged, a static valve)')


def reversal_param() -> Any:
    """The dataclass field of a controller's ``valve_play_reversal_v``."""
    return param(0.0, unit='V', lo=0.0, hi=1.0, doc='the inverse of the play changes side once the voltage '
                                                    'wanted has reversed by more than this (0: at every reversal)')


def decision_param() -> Any:
    """The dataclass field of a controller's ``valve_play_decision_time_constant_s``."""
    return param(0.0, unit='s', lo=0.0, hi=1.0, doc='the inverse of the play decides a reversal on the voltage '
                                                    'wanted low-passed with this time constant (0: on the '
                                                    'voltage itself)')


def decision_weight(time_constant_s: float, period_s: float) -> float:
    """a = 1 - exp(-T/tau) of the decision's low-pass (module docstring); 1 for tau = 0."""
    return 1.0 - math.exp(-period_s / time_constant_s) if time_constant_s > 0.0 else 1.0


@njit(cache=True, error_model='numpy', inline='always')
def inverse(spool_model_v: float, side: float, decided_v: float, desired_v: float, width_v: float,
            reversal_v: float, decision_weight_v: float) -> tuple[float, float, float]:
    """(command [V], side, decided [V]) that puts a spool with play ``width_v`` at ``desired_v``
    from ``spool_model_v`` (module docstring). ``side`` (+1 or -1) is the side of the play the
    command sits on; ``decided_v`` (v) is ``desired_v`` low-passed with the weight
    ``decision_weight_v`` (a); the side changes once v has reversed by more than ``reversal_v``
    from the spool."""
    if width_v <= 0.0:
        return desired_v, side, desired_v
    # v <- v + a (u_d - v); v = u_d exactly for a = 1 (tau = 0)
    if decision_weight_v >= 1.0:
        decided_v = desired_v
    else:
        decided_v += decision_weight_v * (desired_v - decided_v)
    if side > 0.0 and decided_v < spool_model_v - reversal_v:
        side = -1.0
    elif side < 0.0 and decided_v > spool_model_v + reversal_v:
        side = 1.0
    # u = u_d + sigma w/2, within the valve's 0..10 V
    return min(max(desired_v + 0.5 * width_v * side, 0.0), FULL_SCALE_V), side, decided_v


@njit(cache=True, error_model='numpy', inline='always')
def spool_after(spool_model_v: float, command_v: float, width_v: float) -> float:
    """The model's spool position [V] after ``command_v``: the play operator
    y = min(max(y_prev, u - w/2), u + w/2) (after :func:`inverse` it is ``desired_v``, unless clamped,
    at a reversal of 0; within the reversal of it otherwise)."""
    half = 0.5 * width_v
    return min(max(spool_model_v, command_v - half), command_v + half)

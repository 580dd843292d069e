"""Inverse of the valve spool's hysteresis (backlash), the last stage of both controllers.

A proportional valve's spool has play: with a backlash of width w on the command, the spool
follows y_k = min(max(y_{k-1}, u_k - w/2), u_k + w/2) (the play operator), so near a reversal the
command moves by up to w before the spool moves at all. Held around the closed centre, where a
pressure hold leaves the valve, an integrating controller then hunts in a limit cycle.

The inverse keeps a model y of the spool's position behind the play and the side sigma (+1 or
-1) of the play its command sits on. For the position the controller wants, u_d, it commands

    sigma <- -1  if sigma > 0 and u_d < y - r,
    sigma <- +1  if sigma < 0 and u_d > y + r,
    u = u_d + sigma w/2,

and y follows the play operator on the command actually sent (so a clamped or safe-state command
keeps the model true). With r = 0 the play operator maps u back to y = u_d exactly; with r > 0
the spool ignores reversals of u_d smaller than r and stays within r of it (|y - u_d| <= r), so
the command jumps by w only at reversals larger than r: sensor noise reverses u_d nearly every
period, and r (``valve_play_reversal_v``, searched by the tuner for both controllers) trades that
chatter of the command against the error. `test_backlash.py` checks both against the simulator's
play operator. The command is clamped to the valve's 0..10 V; w = 0 passes u_d through unchanged
(the seed's static valve). The width is measured on the flow bench (`pneumatic-arc
identify-valve`: the voltage shift between the sweep up and the sweep down at equal flow).
"""

from __future__ import annotations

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


@njit(cache=True, error_model='numpy', inline='always')
def inverse(spool_model_v: float, side: float, desired_v: float, width_v: float,
            reversal_v: float) -> tuple[float, float]:
    """(command [V], side) that puts a spool with play ``width_v`` at ``desired_v`` from
    ``spool_model_v`` (module docstring). ``side`` (+1 or -1) is the side of the play the command
    sits on; it changes once ``desired_v`` has reversed by more than ``reversal_v`` from the spool."""
    if width_v <= 0.0:
        return desired_v, side
    if side > 0.0 and desired_v < spool_model_v - reversal_v:
        side = -1.0
    elif side < 0.0 and desired_v > spool_model_v + reversal_v:
        side = 1.0
    return min(max(desired_v + 0.5 * width_v * side, 0.0), FULL_SCALE_V), side


@njit(cache=True, error_model='numpy', inline='always')
def spool_after(spool_model_v: float, command_v: float, width_v: float) -> float:
    """The model's spool position [V] after ``command_v``: the play operator
    y = min(max(y_prev, u - w/2), u + w/2) (after :func:`inverse` it is ``desired_v``, unless clamped,
    at a reversal of 0; within the reversal of it otherwise)."""
    half = 0.5 * width_v
    return min(max(spool_model_v, command_v - half), command_v + half)

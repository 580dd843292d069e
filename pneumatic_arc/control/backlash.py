"""Inverse of the valve spool's hysteresis (backlash), the last stage of both controllers.

A proportional valve's spool has play: with a backlash of width w on the command, the spool
follows y_k = min(max(y_{k-1}, u_k - w/2), u_k + w/2) (the play operator), so near a reversal the
command moves by up to w before the spool moves at all. Held around the closed centre, where a
pressure hold leaves the valve, an integrating controller then hunts in a limit cycle.

The inverse keeps a model y of the spool's position behind the play and the side sigma (+1 or
-1) of the play its command sits on. For the position the controller wants, u_d, it commands

    v_k = v_{k-1} + a (u_d - v_{k-1}),            a = 1 - exp(-T/tau),
    s_k = s_{k-1} + b (|v_k - v_{k-1}| - s_{k-1}),  b = 1 - exp(-T/tau_s),
    r_k = r + kappa s_k,
    sigma <- -1  if sigma > 0 and v_k < y - r_k,
    sigma <- +1  if sigma < 0 and v_k > y + r_k,
    u = u_d + sigma w/2,

and y follows the play operator on the command actually sent (so a clamped or safe-state command
keeps the model true). v is what the side is decided on: u_d low-passed with the time constant
tau (``valve_play_decision_time_constant_s``; 0 gives a = 1, v = u_d). r_k is how far v must
reverse from the spool before the side changes: a fixed part r (``valve_play_reversal_v``) and
kappa (``valve_play_reversal_noise_ratio``) times s, the mean change of v from one period to the
next over about tau_s (``valve_play_noise_time_constant_s``), which at rest is the sensor noise
passed to the wanted voltage. With r = 0, kappa = 0 and tau = 0 the play operator maps u back to
y = u_d exactly; with r_k > 0 the spool ignores reversals of u_d smaller than r_k and stays within
r_k of it (for tau = 0), so the command jumps by w only at reversals larger than r_k. Sensor noise
reverses u_d nearly every period: r_k trades that chatter of the command against the error. A
fixed r must be set for the noisiest plant it meets; kappa s follows the noise the controller
actually sees, so a quiet rig gets a small reversal and a noisy one a large one. For
u_d = m + A (-1)^k the side holds once r_k > 2A / (2 - a), which for r = 0 is kappa > 1/a
(docs/equations.md, "The spool's play"). r, kappa and tau are searched by the tuner for both
controllers; `test_backlash.py` checks the inverse against the simulator's play operator and
both thresholds. The command is clamped to the valve's 0..10 V; w = 0 passes u_d through
unchanged (the seed's static valve). The width is measured on the flow bench (`pneumatic-arc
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
                                                    'wanted has reversed by more than this, plus the noise part '
                                                    '(0 and no noise part: at every reversal)')


def decision_param() -> Any:
    """The dataclass field of a controller's ``valve_play_decision_time_constant_s``."""
    return param(0.0, unit='s', lo=0.0, hi=1.0, doc='the inverse of the play decides a reversal on the voltage '
                                                    'wanted low-passed with this time constant (0: on the '
                                                    'voltage itself)')


def noise_ratio_param() -> Any:
    """The dataclass field of a controller's ``valve_play_reversal_noise_ratio``."""
    return param(0.0, unit='1', lo=0.0, hi=100.0, doc='the reversal grows by this times the mean change of the '
                                                      'voltage wanted from one period to the next (its noise; '
                                                      '0: a fixed reversal)')


def noise_time_constant_param() -> Any:
    """The dataclass field of a controller's ``valve_play_noise_time_constant_s``."""
    return param(0.1, unit='s', lo=1e-3, hi=10.0, doc="the mean change of the voltage wanted (the reversal's "
                                                      'noise part) is taken over about this time')


@njit(cache=True, error_model='numpy', inline='always')
def inverse(spool_model_v: float, side: float, decided_v: float, noise_v: float, desired_v: float, width_v: float,
            reversal_v: float, decision_weight_v: float, noise_ratio: float,
            noise_weight: float) -> tuple[float, float, float, float]:
    """(command [V], side, decided [V], noise [V]) that puts a spool with play ``width_v`` at
    ``desired_v`` from ``spool_model_v`` (module docstring). ``side`` (+1 or -1) is the side of the
    play the command sits on; ``decided_v`` (v) is ``desired_v`` low-passed with the weight
    ``decision_weight_v`` (a); ``noise_v`` (s) the mean |change of v| a period, averaged with the
    weight ``noise_weight`` (b). The side changes once v has reversed from the spool by more than
    ``reversal_v`` + ``noise_ratio`` s."""
    if width_v <= 0.0:
        return desired_v, side, desired_v, noise_v
    # v_k = v_{k-1} + a (u_d - v_{k-1}); v = u_d exactly for a = 1 (tau = 0)
    previous_v = decided_v
    if decision_weight_v >= 1.0:
        decided_v = desired_v
    else:
        decided_v += decision_weight_v * (desired_v - decided_v)
    # s_k = s_{k-1} + b (|v_k - v_{k-1}| - s_{k-1}); r_k = r + kappa s_k
    noise_v += noise_weight * (abs(decided_v - previous_v) - noise_v)
    reversal = reversal_v + noise_ratio * noise_v
    if side > 0.0 and decided_v < spool_model_v - reversal:
        side = -1.0
    elif side < 0.0 and decided_v > spool_model_v + reversal:
        side = 1.0
    # u = u_d + sigma w/2, within the valve's 0..10 V
    return min(max(desired_v + 0.5 * width_v * side, 0.0), FULL_SCALE_V), side, decided_v, noise_v


@njit(cache=True, error_model='numpy', inline='always')
def spool_after(spool_model_v: float, command_v: float, width_v: float) -> float:
    """The model's spool position [V] after ``command_v``: the play operator
    y = min(max(y_prev, u - w/2), u + w/2) (after :func:`inverse` it is ``desired_v``, unless clamped,
    at a reversal of 0; within the reversal of it otherwise)."""
    half = 0.5 * width_v
    return min(max(spool_model_v, command_v - half), command_v + half)

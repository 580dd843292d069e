"""The error an integrator integrates, scheduled so that it integrates the sensor's noise slowly.

Both controllers integrate the pressure error: ARC's disturbance estimate d_p0_hat (Eq. 16) and
PID's I. At rest the error they see is mostly the sensor's noise, and an integrator that is fast
enough for a fast transient passes that noise into the true pressure (docs/equations.md, "What the
sensor noise costs": the adaptation is most of ARC's noise bandwidth). So both integrate

    psi(e) = e (rho + (1 - rho) min(1, (e / e_s)^2))

instead of e: at the full rate once |e| >= e_s, at rho times it for |e| << e_s. psi is odd,
continuous and strictly increasing for rho > 0 (psi' = rho + 3 (1 - rho) (e/e_s)^2 inside, 1
outside), so it is zero only at e = 0 and the integrator still removes any steady error; for ARC
the seed's Lyapunov argument holds with Psi(e) = integral_0^e psi in place of e^2/2
(docs/equations.md). rho = 1 is the plain integrator of the seed (and of a textbook PID), e_s
then does nothing. ``test_error_schedule.py`` checks these properties.
"""

from __future__ import annotations

from typing import Any

from numba import njit

from plant_sim.param_spec import param


def ratio_param(what: str) -> Any:
    """The dataclass field rho of one controller's integrator (ArcParams, PidParams)."""
    return param(1.0, unit='1', lo=0.0, hi=1.0, lo_open=True,
                 doc=f'{what} integrates the error at this fraction of its rate while |e| << the error scale '
                     '(1: the plain integrator; docs/equations.md)')


def scale_param(what: str) -> Any:
    """The dataclass field e_s [Pa] of one controller's integrator."""
    return param(1000.0, unit='Pa', lo=0.0, lo_open=True, hi=1e7,
                 doc=f'{what} integrates at its full rate once |e| exceeds this')


@njit(cache=True, error_model='numpy', inline='always')
def scheduled(error: float, ratio: float, scale: float) -> float:
    """psi(e) = e (rho + (1 - rho) min(1, (e/e_s)^2)) (module docstring), in the unit of ``error``
    (``scale`` in the same unit)."""
    if ratio >= 1.0:
        return error
    r = error / scale
    return error * (ratio + (1.0 - ratio) * min(1.0, r * r))

"""The reference handed ahead of time: a preview of p_bd, dp_bd/dt and the desired motion (x_d, v_d, a_d, jerk).

The trajectory generator publishes the next ``horizon`` control periods of the reference every
half horizon instead of one message per period (the way trajectory_msgs hands a joint trajectory
to a controller). A controller keeps a :class:`PreviewBuffer` and samples it at each period's
stamp. A newer preview replaces an older one from its first point on, so the reference can still
change live; a period no preview covers has no reference, and the controller does not answer it
(in real time the bridge then puts the valves in the safe state).

Point i of a preview starting at step k0 is the reference at t = (k0 + i) * period_s, the same
float the in-process runner computes, so the graph stays equal to the runner bit for bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pneumatic_arc.experiment.motion import MotionReference
from pneumatic_arc.experiment.trajectories import Reference, sample_reference


@dataclass(frozen=True)
class Preview:
    """``n`` reference points from ``start_ns`` on, ``period_ns`` apart."""

    start_ns: int
    period_ns: int
    pressure_pa: np.ndarray
    rate_pa_per_s: np.ndarray
    position_m: np.ndarray
    velocity_m_per_s: np.ndarray | None = None
    acceleration_m_per_s2: np.ndarray | None = None
    jerk_m_per_s3: np.ndarray | None = None
    """The motion's derivatives (None or shorter than the pressure's: a preview that carries none; NaN where the
    motion defines none)."""

    @property
    def end_ns(self) -> int:
        """The stamp just past the last point."""
        return self.start_ns + len(self.pressure_pa) * self.period_ns


def make_preview(reference: Reference, motion: MotionReference, first_step: int, points: int, period_s: float,
                 period_ns: int) -> Preview:
    """Points ``first_step`` .. ``first_step + points - 1`` of the reference and the motion
    (compiled loops: the trajectory node builds one every half horizon in its thread)."""
    p, dp = sample_reference(reference, first_step, points, period_s)
    x, v, a, j = motion.desired_motion(first_step, points, period_s)
    return Preview(first_step * period_ns, period_ns, p, dp, x, v, a, j)


class PreviewBuffer:
    """The previews a controller holds; ``sample(ns)`` is the reference at a period's stamp."""

    def __init__(self) -> None:
        self._previews: list[Preview] = []

    def add(self, preview: Preview) -> None:
        """Take a new preview: it replaces what older ones said from its first point on."""
        kept = [p for p in self._previews if p.start_ns < preview.start_ns]
        self._previews = [*kept, preview]

    def sample(self, ns: int, *, ahead: bool = False) -> tuple[float, float, float, float, float, float] | None:
        """(p_bd [Pa], dp_bd/dt [Pa/s], x_d [m], v_d [m/s], a_d [m/s^2], jerk [m/s^3]) at stamp ``ns``, or
        None where no preview covers it (NaN for the motion's derivatives where a preview carries none).
        A look ``ahead`` of the period being answered keeps what lies before it."""
        previews = self._previews
        for j in range(len(previews) - 1, -1, -1):
            p = previews[j]
            if ns < p.start_ns:
                continue
            # an older preview holds only up to where the next newer one starts
            end = p.end_ns if j == len(previews) - 1 else min(p.end_ns, previews[j + 1].start_ns)
            if ns >= end:
                return None
            i = (ns - p.start_ns) // p.period_ns
            if j > 0 and not ahead:
                del previews[:j]  # stamps only move forward: what lies before p is done with
            v_d, a_d, jerk = (math.nan if d is None or i >= len(d) else float(d[i])
                              for d in (p.velocity_m_per_s, p.acceleration_m_per_s2, p.jerk_m_per_s3))
            return float(p.pressure_pa[i]), float(p.rate_pa_per_s[i]), float(p.position_m[i]), v_d, a_d, jerk
        return None

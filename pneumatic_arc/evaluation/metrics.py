"""Tracking metrics (DESIGN.md, "Scenarios and metrics").

For a window of samples with error e = p_b - p_bd (measured, and the same on the true pressure):
max |e|, mean |e| (the seed's "average"), RMS, steady-state mean |e| over the last 2 s of a step
scenario, and the control input's total variation per second sum |u_k - u_{k-1}| / T_window
(smoothness, seed Fig. 9).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Protocol

import numpy as np

STEADY_WINDOW_S = 2.0


@dataclass(frozen=True)
class ErrorMetrics:
    """Error statistics of one window [Pa]."""

    max_abs_error_pa: float
    mean_abs_error_pa: float
    rms_error_pa: float
    steady_state_error_pa: float | None

    def as_dict(self) -> dict[str, float | None]:
        """Plain dict for strict JSON: a value the window cannot have (no samples) is None, never NaN."""
        return {k: None if isinstance(v, float) and not np.isfinite(v) else v for k, v in asdict(self).items()}


def error_metrics(time_s: np.ndarray, error_pa: np.ndarray, *, start_s: float, end_s: float | None = None,
                  steady: bool = False) -> ErrorMetrics:
    """Metrics of ``error_pa`` over start_s <= t < end_s (end: the last sample)."""
    end = np.inf if end_s is None else end_s
    mask = (time_s >= start_s) & (time_s < end) & np.isfinite(error_pa)
    if not np.any(mask):
        nan = float('nan')
        return ErrorMetrics(nan, nan, nan, None)
    e = np.abs(error_pa[mask])
    steady_value = None
    if steady:
        t_last = time_s[mask][-1]
        tail = mask & (time_s > t_last - STEADY_WINDOW_S)
        steady_value = float(np.mean(np.abs(error_pa[tail])))
    return ErrorMetrics(float(np.max(e)), float(np.mean(e)), float(np.sqrt(np.mean(e**2))), steady_value)


def total_variation_per_s(time_s: np.ndarray, control_v: np.ndarray, *, start_s: float) -> float:
    """sum |u_k - u_{k-1}| over the window divided by its length [V/s].

    A period without a command (real time: the rig held the last one) adds no variation.
    """
    mask = (time_s >= start_s) & np.isfinite(control_v)
    u = control_v[mask]
    if len(u) < 2:
        return float('nan')
    span = float(time_s[mask][-1] - time_s[mask][0])
    return float(np.sum(np.abs(np.diff(u))) / span) if span > 0 else float('nan')


def _fraction(flags: np.ndarray) -> float:
    """The share of True in ``flags``; NaN for none (a window without samples), without numpy's warning."""
    return float(np.mean(flags)) if len(flags) else float('nan')


def summarize(data: dict[str, np.ndarray], *, start_s: float, steady: bool,
              motion: tuple[float, float] | None) -> dict[str, object]:
    """The metrics block of ``simulate --json`` and ``evaluate --json`` for one run's series.

    A real rig has no true pressure: where the true series is all NaN, ``true`` is None (n/a) and
    the travel is taken from the measured position.
    """
    t = data['time_s']
    measured = data['p_b_measured_pa'] - data['p_b_desired_pa']
    true = data['p_b_true_pa'] - data['p_b_desired_pa']
    has_truth = bool(np.any(np.isfinite(data['p_b_true_pa'])))
    result: dict[str, object] = {
        'measured': error_metrics(t, measured, start_s=start_s, steady=steady).as_dict(),
        'true': error_metrics(t, true, start_s=start_s, steady=steady).as_dict() if has_truth else None,
        'moving': (error_metrics(t, measured, start_s=motion[0], end_s=motion[1]).as_dict() if motion else None),
        'control_tv_v_per_s': total_variation_per_s(t, data['u_b_v'], start_s=start_s),
        'saturated_fraction': _fraction(data['saturated'][t >= start_s] > 0.5),
    }
    x = data['x_true_m'] if has_truth else data['x_measured_m']
    if motion is not None:
        inside = (t >= motion[0]) & (t <= motion[1])
        travel = float(np.nanmax(x[inside]) - x[np.isfinite(x)][0]) if np.any(np.isfinite(x[inside])) else None
        result['travel_achieved_m'] = travel
    return result


class Windows(Protocol):
    """Where a scenario's metrics are taken (:class:`pneumatic_arc.experiment.scenario.Scenario`)."""

    @property
    def metrics_start_s(self) -> float: ...

    def is_step(self) -> bool: ...

    def motion_interval(self) -> tuple[float, float] | None: ...


def summarize_scenario(data: dict[str, np.ndarray], sc: Windows) -> dict[str, object]:
    """:func:`summarize` over the windows of the scenario ``sc`` that produced ``data``."""
    return summarize(data, start_s=sc.metrics_start_s, steady=sc.is_step(), motion=sc.motion_interval())


@dataclass(frozen=True)
class TrueFigures:
    """The figures results are quoted in: the true error's mean and peak [Pa], TV(u) [V/s]."""

    mean_pa: float
    peak_pa: float
    tv_v_per_s: float

    def cell(self) -> str:
        """'max / mean, TV' in kPa and V/s, as the docs' tables print them."""
        return f'{self.peak_pa / 1e3:.3f} / {self.mean_pa / 1e3:.3f}, {self.tv_v_per_s:.1f}'


def true_figures(data: dict[str, np.ndarray], sc: Windows) -> TrueFigures:
    """The :class:`TrueFigures` of a simulated run of ``sc`` (NaN where it has no true pressure)."""
    m = summarize_scenario(data, sc)
    true = m['true']
    tv = m['control_tv_v_per_s']
    assert isinstance(tv, float)
    if not isinstance(true, dict):
        return TrueFigures(math.nan, math.nan, tv)
    mean, peak = true['mean_abs_error_pa'], true['max_abs_error_pa']  # None: a window without samples
    return TrueFigures(math.nan if mean is None else mean, math.nan if peak is None else peak, tv)

"""Position metrics of a run whose valve A tracks a motion reference (pure functions of the run's arrays).

For a window from ``metrics.start_s`` on, with e_x = x - x_d (the simulator's true position, and
the measured one beside it): max |e_x|, mean |e_x| and RMS, valve A's total variation per second
and its saturated share. For each point-to-point move (it leaves rest at ``start``, the reference
comes to rest on its target at ``stop``, and the dwell lasts to ``end``, the next move's start or
the run's end):

- ``overshoot_m``: how far the carriage went past the target in the move's direction (0 if never);
- ``settling_time_s``: from ``stop`` to the first period from which |e_x| stays within ``band_m``
  to the dwell's end (None if it never does);
- ``final_error_m``: the largest |e_x| from ``stop + final_after_s`` to the dwell's end;
- ``peak_to_peak_m``: max x - min x over the same stretch (hunting at rest shows here);
- ``motion_complete_s``: from ``stop`` to the first period the controller said "motion complete"
  (None where it never did or does not say).

``band_m`` (20 µm, four times the position sensor's noise) and ``final_after_s`` (0.3 s) are the
aims' (docs/explanation/motion.md).

Where chamber B sets the cylinder's stiffness, :func:`stiffness_summary` compares the stiffness
k = n A^2 (p_a/V_a + p_b/V_b) of the true pressures and position (the measured ones beside it)
with the reference k_d: max, mean and RMS of |k - k_d| [N/m], and the mean relative to k_d.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

BAND_M = 20e-6
FINAL_AFTER_S = 0.3


@dataclass(frozen=True)
class MoveWindow:
    """One move: where it leaves rest, where the reference stops on ``target_m``, where its dwell ends [s]."""

    start_s: float
    stop_s: float
    end_s: float
    target_m: float
    direction: float
    """+1 toward larger x, -1 toward smaller."""


class MotionWindows(Protocol):
    """Where a scenario's position metrics are taken (:class:`pneumatic_arc.experiment.scenario.Scenario`)."""

    @property
    def metrics_start_s(self) -> float: ...

    def motion_moves(self) -> list[MoveWindow]: ...

    def stiffness_geometry(self) -> tuple[float, float, float, float] | None: ...


def _finite(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def _window(time_s: np.ndarray, error_m: np.ndarray, start_s: float) -> dict[str, float | None]:
    mask = (time_s >= start_s) & np.isfinite(error_m)
    if not np.any(mask):
        return {'max_abs_error_m': None, 'mean_abs_error_m': None, 'rms_error_m': None}
    e = np.abs(error_m[mask])
    return {'max_abs_error_m': float(np.max(e)), 'mean_abs_error_m': float(np.mean(e)),
            'rms_error_m': float(np.sqrt(np.mean(e**2)))}


def move_metrics(time_s: np.ndarray, position_m: np.ndarray, complete: np.ndarray | None, move: MoveWindow, *,
                 band_m: float = BAND_M, final_after_s: float = FINAL_AFTER_S) -> dict[str, float | None]:
    """The metrics of one move (module docstring)."""
    error = position_m - move.target_m
    inside = (time_s >= move.start_s) & (time_s < move.end_s)
    past = (error * move.direction)[inside]
    overshoot = float(max(0.0, np.nanmax(past))) if len(past) else math.nan
    dwell = (time_s >= move.stop_s) & (time_s < move.end_s)
    out_of_band = np.nonzero(dwell & ~(np.abs(error) <= band_m))[0]
    dwell_index = np.nonzero(dwell)[0]
    settling: float | None = None
    if len(dwell_index):
        if not len(out_of_band):
            settling = 0.0
        elif out_of_band[-1] < dwell_index[-1]:
            settling = float(time_s[out_of_band[-1] + 1] - move.stop_s)
    late = (time_s >= move.stop_s + final_after_s) & (time_s < move.end_s) & np.isfinite(position_m)
    final = float(np.max(np.abs(error[late]))) if np.any(late) else math.nan
    p2p = float(np.ptp(position_m[late])) if np.any(late) else math.nan
    completed: float | None = None
    if complete is not None:
        done = np.nonzero(dwell & (complete > 0.5))[0]
        completed = float(time_s[done[0]] - move.stop_s) if len(done) else None
    return {'target_m': move.target_m, 'stop_s': move.stop_s, 'overshoot_m': _finite(overshoot),
            'settling_time_s': settling, 'final_error_m': _finite(final), 'peak_to_peak_m': _finite(p2p),
            'motion_complete_s': completed}


def position_summary(data: dict[str, np.ndarray], sc: MotionWindows, *,
                     moves: Sequence[MoveWindow] | None = None) -> dict[str, Any]:
    """The position block of ``simulate --json`` and ``evaluate --json`` (module docstring); ``true``
    is None for a run without the simulator's truth (a real rig)."""
    t = data['time_s']
    start = sc.metrics_start_s
    has_truth = bool(np.any(np.isfinite(data['x_true_m'])))
    x_true, x_meas = data['x_true_m'], data['x_measured_m']
    mask = t >= start
    u = data['u_a_v'][mask & np.isfinite(data['u_a_v'])]
    span = float(t[mask][-1] - t[mask][0]) if np.any(mask) else 0.0
    tv = float(np.sum(np.abs(np.diff(u))) / span) if len(u) > 1 and span > 0 else math.nan
    saturated = data.get('saturated_a', np.full(len(t), math.nan))[mask]
    complete = data.get('motion_complete')
    x = x_true if has_truth else x_meas
    chosen = list(sc.motion_moves()) if moves is None else list(moves)
    return {
        'true': _window(t, x_true - data['x_desired_m'], start) if has_truth else None,
        'measured': _window(t, x_meas - data['x_desired_m'], start),
        'control_tv_v_per_s': tv,
        'saturated_fraction': float(np.nanmean(saturated)) if np.any(np.isfinite(saturated)) else 0.0,
        'clamped_periods': int(np.nansum(data['x_desired_clamped'])) if 'x_desired_clamped' in data else 0,
        'moves': [move_metrics(t, x, complete, m) for m in chosen],
    }


def _stiffness(index: float, area_m2: float, dead_volume_m3: float, stroke_m: float, p_a: np.ndarray,
               p_b: np.ndarray, x: np.ndarray) -> np.ndarray:
    """k = n A^2 (p_a / V_a + p_b / V_b) [N/m] of each row."""
    x = np.clip(x, 0.0, stroke_m)
    v_a, v_b = dead_volume_m3 + area_m2 * x, dead_volume_m3 + area_m2 * (stroke_m - x)
    return index * area_m2**2 * (p_a / v_a + p_b / v_b)


def stiffness_summary(data: dict[str, np.ndarray], *, start_s: float, index: float, area_m2: float,
                      dead_volume_m3: float, stroke_m: float) -> dict[str, Any] | None:
    """The stiffness block (module docstring); None for a run whose reference is not a stiffness."""
    k_d = data.get('stiffness_desired_n_per_m')
    if k_d is None or not np.any(np.isfinite(k_d)):
        return None
    t = data['time_s']
    out: dict[str, Any] = {}
    for name, p_a, p_b, x in (('true', 'p_a_true_pa', 'p_b_true_pa', 'x_true_m'),
                              ('measured', 'p_a_measured_pa', 'p_b_measured_pa', 'x_measured_m')):
        k = _stiffness(index, area_m2, dead_volume_m3, stroke_m, data[p_a], data[p_b], data[x])
        mask = (t >= start_s) & np.isfinite(k) & np.isfinite(k_d)
        if not np.any(mask):
            out[name] = None
            continue
        e = np.abs(k[mask] - k_d[mask])
        out[name] = {'max_abs_error_n_per_m': float(np.max(e)), 'mean_abs_error_n_per_m': float(np.mean(e)),
                     'rms_error_n_per_m': float(np.sqrt(np.mean(e**2))),
                     'mean_relative_error': float(np.mean(e / k_d[mask]))}
    return out


def summarize_motion(data: dict[str, np.ndarray], sc: MotionWindows) -> dict[str, Any]:
    """``position`` (where the run has a motion reference) and ``stiffness`` (where chamber B set one)
    blocks of ``simulate --json`` and ``evaluate --json``; None where a run has neither."""
    geometry = sc.stiffness_geometry()
    position = position_summary(data, sc) if np.any(np.isfinite(data['x_desired_m'])) else None
    stiffness = None
    if geometry is not None:
        index, area, volume, stroke = geometry
        stiffness = stiffness_summary(data, start_s=sc.metrics_start_s, index=index, area_m2=area,
                                      dead_volume_m3=volume, stroke_m=stroke)
    return {'position': position, 'stiffness': stiffness}

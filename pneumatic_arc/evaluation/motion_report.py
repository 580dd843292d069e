"""Markdown tables of the carriage's closed-loop motion, beside chamber B's table (:mod:`.report`).

For every run whose valve A ran in closed loop: the position error |e_x| = |x - x_d| over the
metrics window (max, mean, RMS; measured, and true where the simulator ran), valve A's total
variation and saturated share; each point-to-point move's overshoot, settling time, final error,
peak to peak at rest and when the controller said "motion complete"; and, where chamber B set the
cylinder's stiffness, |k - k_d|. The values are :func:`~.motion_metrics.summarize_motion`'s (the
``position`` and ``stiffness`` blocks of ``--json``). Runs with valve A in open loop add nothing.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from pneumatic_arc.control import registry
from pneumatic_arc.experiment.scenario import Scenario

Row = tuple[Scenario, str, dict[str, Any]]
"""(scenario, valve B's controller, the run's summary) as :func:`.report.comparison_table` takes them."""


def closed_loop(summary: dict[str, Any]) -> bool:
    """Whether the run's valve A tracked the position in closed loop (and has the position block)."""
    motion = summary.get('motion_controller') or 'open_loop'
    return registry.spec(motion).closed_loop_motion and summary.get('position') is not None


def run_label(kind: str, summary: dict[str, Any]) -> str:
    """``ARC`` for valve A in open loop, ``ARC + motion_arc`` where it ran in closed loop."""
    return kind.upper() + (f" + {summary['motion_controller']}" if closed_loop(summary) else '')


def _mm(value: float | None, digits: int = 3) -> str:
    return 'n/a' if value is None else f'{value * 1e3:.{digits}f}'


def _um(value: float | None) -> str:
    return '-' if value is None else f'{value * 1e6:.1f}'


def _s(value: float | None) -> str:
    return '-' if value is None else f'{value:.3f}'


def position_table(rows: Sequence[Row], labels: Sequence[str]) -> str:
    """One row per closed-loop run: |e_x| measured and true [mm], valve A's TV and saturated share."""
    lines = ['| scenario | controllers | max [mm] | mean [mm] | rms [mm] | true max [mm] | true mean [mm] '
             '| true rms [mm] | TV(u_a) [V/s] | valve A saturated |', '|' + '---|' * 10]
    for (sc, _, m), label in zip(rows, labels, strict=True):
        if not closed_loop(m):
            continue
        p = m['position']
        meas, true = p['measured'], p['true'] or {}
        lines.append(f"| {sc.name} | {label} | {_mm(meas['max_abs_error_m'])} | {_mm(meas['mean_abs_error_m'], 4)} | "
                     f"{_mm(meas['rms_error_m'], 4)} | {_mm(true.get('max_abs_error_m'))} | "
                     f"{_mm(true.get('mean_abs_error_m'), 4)} | {_mm(true.get('rms_error_m'), 4)} | "
                     f"{p['control_tv_v_per_s']:.2f} | {p['saturated_fraction']:.1%} |")
    return '\n'.join(lines)


def moves_table(rows: Sequence[Row], labels: Sequence[str]) -> str:
    """One row per move of every closed-loop run (on the true position; a rig's on the measured one)."""
    lines = ['| scenario | controllers | move | target [m] | overshoot [µm] | settling [s] | final error [µm] '
             '| peak to peak at rest [µm] | motion complete after [s] |', '|' + '---|' * 9]
    for (sc, _, m), label in zip(rows, labels, strict=True):
        if not closed_loop(m):
            continue
        for i, mv in enumerate(m['position']['moves']):
            lines.append(f"| {sc.name} | {label} | {i + 1} | {mv['target_m']:.3f} | {_um(mv['overshoot_m'])} | "
                         f"{_s(mv['settling_time_s'])} | {_um(mv['final_error_m'])} | {_um(mv['peak_to_peak_m'])} | "
                         f"{_s(mv['motion_complete_s'])} |")
    return '\n'.join(lines) if len(lines) > 2 else ''


def stiffness_table(rows: Sequence[Row], labels: Sequence[str]) -> str:
    """One row per run where chamber B set the stiffness: |k - k_d| of the true (else measured) state."""
    lines = ['| scenario | controllers | of | max [N/m] | mean [N/m] | mean / k_d |', '|' + '---|' * 6]
    for (sc, _, m), label in zip(rows, labels, strict=True):
        stiffness = m.get('stiffness') or {}
        which = 'true' if stiffness.get('true') else 'measured'
        k = stiffness.get(which)
        if k:
            lines.append(f"| {sc.name} | {label} | {which} | {k['max_abs_error_n_per_m']:.0f} | "
                         f"{k['mean_abs_error_n_per_m']:.0f} | {k['mean_relative_error']:.1%} |")
    return '\n'.join(lines) if len(lines) > 2 else ''


def motion_tables(rows: Sequence[Row], labels: Sequence[str]) -> str:
    """The position, moves and stiffness tables, blank-line separated; '' when no run moved in closed loop."""
    if not any(closed_loop(m) for _, _, m in rows):
        return ''
    tables = [position_table(rows, labels), moves_table(rows, labels), stiffness_table(rows, labels)]
    return '\n\n'.join(t for t in tables if t)

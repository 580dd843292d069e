"""The seed's figures (and a few it does not show) from recorded series, as PNG files.

Fig. 4 the carriage's motion (open loop in the seed), Fig. 5/7 pressure tracking, Fig. 6/8
tracking errors, Fig. 9 control inputs; beyond the seed: ARC's estimates (d_p0_hat, C_q
coefficients), the Kalman innovation and, where valve A tracks a position reference, the
closed-loop motion (position, error, both valves). Runs of one scenario share their axes, so ARC
and PID are compared on one figure, a colour a run (:func:`colours`). Units: kPa, s, V, mm. A
parameter changed during a run (``ros2 param set``) is a dotted vertical line at its time on every
time axis, in the run's colour, named on the top one.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt
import numpy as np

COLOURS = {'arc': 'tab:blue', 'pid': 'tab:red', 'motion_arc': 'tab:blue', 'motion_pid': 'tab:red'}


@dataclass(frozen=True)
class Series:
    """One run to draw: its label, scenario name, controller and columns (runner/bag names).

    ``metrics_start_s`` is where the metrics window starts (the scenario's ``metrics.start_s``), so the
    max and mean marked on the error figure are the table's; ``noise_floor_kpa`` is the chamber B
    sensor's own (max, mean) |error| over that window (``report.noise_floor_kpa``), drawn as the floor
    no controller's measured error can go below."""

    label: str
    scenario: str
    controller: str
    data: dict[str, np.ndarray]
    changes: tuple[tuple[float, str], ...] = ()
    """(session time [s], what was set) of each parameter changed during the run."""
    metrics_start_s: float = 0.0
    noise_floor_kpa: tuple[float, float] | None = None
    motion_controller: str = 'open_loop'
    """Valve A's controller where it tracked the position in closed loop; ``open_loop`` otherwise."""

    @property
    def closed_loop_motion(self) -> bool:
        return self.motion_controller != 'open_loop'


def colours(runs: Sequence[Series]) -> list[str]:
    """A colour per run: the controller's own (ARC blue, PID red; valve A's where it ran in closed loop)
    while no two runs share a controller, else one of matplotlib's cycle per run."""
    own = [COLOURS.get(r.motion_controller if r.closed_loop_motion else r.controller) for r in runs]
    if None not in own and len(set(own)) == len(own):
        return [str(c) for c in own]
    return [f'C{i % 10}' for i in range(len(runs))]


def motion_title(name: str, runs: Sequence[Series]) -> str:
    """The carriage's figure's title: the seed's Fig. 4 where valve A ran open loop, else what it ran."""
    closed = list(dict.fromkeys(r.motion_controller for r in runs if r.closed_loop_motion))
    if not closed:
        return f'{name}: open-loop motion of the carriage (seed Fig. 4)'
    loop = f'closed loop ({", ".join(closed)})'
    return f'{name}: motion of the carriage, valve A in ' + (
        loop if all(r.closed_loop_motion for r in runs) else f'open loop and {loop}')


def _mark_changes(fig: plt.Figure, runs: Sequence[Series]) -> None:
    """Each run's parameter changes on every axis of ``fig`` (all time axes), named on the top one."""
    for r, colour in zip(runs, colours(runs), strict=True):
        for time_s, label in r.changes:
            for i, ax in enumerate(fig.axes):
                ax.axvline(time_s, color=colour, ls=':', lw=1.0)
                if i == 0:
                    ax.annotate(f'{r.label}: {label}', xy=(time_s, 1.0), xycoords=('data', 'axes fraction'),
                                rotation=90, ha='right', va='top', fontsize=7)


def _save(fig: plt.Figure, path: Path, runs: Sequence[Series] = ()) -> Path:
    _mark_changes(fig, runs)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _axes(title: str, ylabel: str, rows: int = 1) -> tuple[plt.Figure, list[plt.Axes]]:
    fig, axes = plt.subplots(rows, 1, figsize=(9, 3.2 * rows), sharex=True, squeeze=False)
    axs = [a for a in axes[:, 0]]
    axs[0].set_title(title)
    for a in axs:
        a.grid(True, alpha=0.3)
        a.set_ylabel(ylabel)
    axs[-1].set_xlabel('time [s]')
    return fig, axs


def draw(runs: Sequence[Series], out_dir: Path) -> list[Path]:
    """Every figure for each scenario among ``runs``; returns the files written."""
    out_dir.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    for name in sorted({r.scenario for r in runs}):
        group = sorted((r for r in runs if r.scenario == name), key=lambda r: r.controller == 'arc')  # ARC on top
        written += _scenario_figures(name, group, out_dir)
    return written


def _has_truth(r: Series) -> bool:
    """False for a rig's recording (the true series are all NaN)."""
    return bool(np.any(np.isfinite(r.data['p_b_true_pa'])))


def _scenario_figures(name: str, group: list[Series], out: Path) -> list[Path]:
    files = []
    first = group[0].data
    t0 = first['time_s']
    colour = colours(group)
    files.append(_save(carriage_figure(name, group), out / f'{name}_fig4_motion.png', group))
    # Fig. 5/7: tracking
    fig, (ax,) = _axes(f'{name}: chamber B pressure (seed Fig. 5/7)', 'pressure [kPa abs]')
    ax.plot(t0, first['p_b_desired_pa'] / 1e3, 'k--', lw=1, label='desired p_bd')
    for r, c in zip(group, colour, strict=True):
        ax.plot(r.data['time_s'], r.data['p_b_measured_pa'] / 1e3, color=c, lw=0.6, alpha=0.6,
                label=f'{r.label} measured')
        if _has_truth(r):
            ax.plot(r.data['time_s'], r.data['p_b_true_pa'] / 1e3, color=c, lw=1.2, label=f'{r.label} true')
    ax.legend()
    files.append(_save(fig, out / f'{name}_fig5_tracking.png', group))
    # Fig. 6/8: errors
    files.append(_save(error_figure(name, group), out / f'{name}_fig6_errors.png', group))
    # Fig. 9: control inputs
    fig, (ax,) = _axes(f'{name}: control input of valve B (seed Fig. 9)', 'valve B [V]')
    for r, c in zip(group, colour, strict=True):
        ax.plot(r.data['time_s'], r.data['u_b_v'], color=c, lw=0.7, label=r.label)
    ax.legend()
    files.append(_save(fig, out / f'{name}_fig9_control.png', group))
    # beyond the seed: ARC's estimates and the Kalman innovation
    arc_runs = [r for r in group if r.controller == 'arc' and np.any(np.isfinite(r.data['d_p0_hat_pa_per_s']))]
    if arc_runs:
        fig, axs = _axes(f'{name}: ARC estimates', 'd_p0_hat [kPa/s]', rows=2)
        for r in arc_runs:
            d = r.data
            axs[0].plot(d['time_s'], d['d_p0_hat_pa_per_s'] / 1e3, label=r.label)
            for key in ('cq_in_a0', 'cq_in_a1', 'cq_in_a2', 'cq_out_a0', 'cq_out_a1', 'cq_out_a2'):
                axs[1].plot(d['time_s'], d[key], lw=0.9, label=key)
        axs[1].set_ylabel('C_q coefficients [1]')
        axs[1].legend(ncol=3, fontsize=8)
        files.append(_save(fig, out / f'{name}_arc_estimates.png', arc_runs))
    motion_runs = [r for r in group if np.any(np.isfinite(r.data['x_error_m']))]
    if motion_runs:
        files.append(_save(motion_figure(name, motion_runs), out / f'{name}_motion_tracking.png', motion_runs))
    fig, (ax,) = _axes(f'{name}: Kalman innovation of chamber B', 'innovation [kPa]')
    for r, c in zip(group, colour, strict=True):
        ax.plot(r.data['time_s'], r.data['innovation_b_pa'] / 1e3, color=c, lw=0.5, label=r.label)
    ax.legend()
    files.append(_save(fig, out / f'{name}_kalman_innovation.png', group))
    return files


def carriage_figure(name: str, group: Sequence[Series]) -> plt.Figure:
    """The carriage's position and valve A's command of every run, a colour a run (:func:`colours`); the
    seed's Fig. 4 where valve A ran open loop, titled by what it ran otherwise (:func:`motion_title`)."""
    fig, (ax_x, ax_u) = _axes(motion_title(name, group), 'position [mm]', rows=2)
    first = group[0].data
    if np.any(np.isfinite(first['x_desired_m'])):
        ax_x.plot(first['time_s'], 1e3 * first['x_desired_m'], 'k--', lw=1, label='desired')
    for r, c in zip(group, colours(group), strict=True):
        # a rig has no true position: its measured one
        x = r.data['x_true_m'] if _has_truth(r) else r.data['x_measured_m']
        ax_x.plot(r.data['time_s'], 1e3 * x, color=c, label=r.label)
        ax_u.plot(r.data['time_s'], r.data['u_a_v'], color=c, lw=0.8, label=r.label)
    ax_u.set_ylabel('valve A [V]')
    ax_x.legend()
    return fig


def motion_figure(name: str, runs: Sequence[Series]) -> plt.Figure:
    """Closed-loop motion: the position and its reference, the error e_x = x - x_d (the true position, the
    measured one dotted beside it) [mm], and both valves' commands [V]; one colour a run."""
    fig, (ax_x, ax_e, ax_u) = _axes(f'{name}: closed-loop motion of the carriage', 'position [mm]', rows=3)
    first = runs[0].data
    ax_x.plot(first['time_s'], 1e3 * first['x_desired_m'], 'k--', lw=1, label='desired x_d')
    for r, colour in zip(runs, colours(runs), strict=True):
        d = r.data
        x = d['x_true_m'] if _has_truth(r) else d['x_measured_m']
        ax_x.plot(d['time_s'], 1e3 * x, color=colour, lw=1.0, label=r.label)
        ax_e.plot(d['time_s'], 1e3 * (x - d['x_desired_m']), color=colour, lw=0.8, label=f'{r.label} e_x')
        ax_e.plot(d['time_s'], 1e3 * (d['x_measured_m'] - d['x_desired_m']), color=colour, lw=0.5, ls=':',
                  label=f'{r.label} measured')
        ax_u.plot(d['time_s'], d['u_a_v'], color=colour, lw=0.7, label=f'{r.label} valve A')
        ax_u.plot(d['time_s'], d['u_b_v'], color=colour, lw=0.7, ls='--', label=f'{r.label} valve B')
    ax_e.set_ylabel('error x - x_d [mm]')
    ax_u.set_ylabel('command [V]')
    for ax in (ax_x, ax_e, ax_u):
        ax.legend(fontsize=8, ncol=2)
    return fig


def error_figure(name: str, group: Sequence[Series]) -> plt.Figure:
    """Measured and true tracking error of every run, each run's max and mean |e| over the metrics
    window marked, and on the measured panel the sensor's noise floor. (The seed's Fig. 6 and 8 show
    the measured error of ARC and PID on its rig.)"""
    from pneumatic_arc.evaluation.metrics import error_metrics

    fig, axs = _axes('', 'error [kPa]', rows=2)
    fig.set_size_inches(11.5, 6.6)
    runs = ' and '.join(dict.fromkeys(r.label for r in group))  # the runs the figure shows, in their order
    fig.suptitle(f'{name}: tracking error e = p_b - p_bd of {runs}, measured (top) and true (bottom)')
    floor = next((r.noise_floor_kpa for r in group if r.noise_floor_kpa is not None), None)
    if floor is not None:
        axs[0].axhspan(-floor[1], floor[1], color='0.6', alpha=0.3, lw=0, zorder=3)
        for sign in (-1.0, 1.0):
            axs[0].axhline(sign * floor[1], color='k', lw=1.2, zorder=4,
                           label=f'sensor noise alone: mean |e| {floor[1]:.2f} kPa' if sign > 0 else None)
            axs[0].axhline(sign * floor[0], color='k', lw=1.0, ls=':', zorder=4,
                           label=f'sensor noise alone: max |e| {floor[0]:.2f} kPa' if sign > 0 else None)
    for r, colour in zip(group, colours(group), strict=True):
        d = r.data
        t = d['time_s']
        for ax, column, lw in ((axs[0], 'p_b_measured_pa', 0.6), (axs[1], 'p_b_true_pa', 0.8)):
            e = d[column] - d['p_b_desired_pa']
            m = error_metrics(t, e, start_s=r.metrics_start_s)
            if not np.isfinite(m.max_abs_error_pa):
                continue
            ax.plot(t, e / 1e3, color=colour, lw=lw, alpha=0.7,
                    label=f'{r.label}: max {m.max_abs_error_pa / 1e3:.2f}, mean {m.mean_abs_error_pa / 1e3:.2f} kPa')
            window = np.flatnonzero((t >= r.metrics_start_s) & np.isfinite(e))
            k = window[np.argmax(np.abs(e[window]))]
            ax.plot(t[k], e[k] / 1e3, 'o', ms=8, mfc='none', mec=colour, mew=1.8, zorder=5)
            for sign in (-1.0, 1.0):
                ax.axhline(sign * m.mean_abs_error_pa / 1e3, color=colour, lw=1.2, ls='--', zorder=5)
    axs[0].set_ylabel('measured error [kPa]')
    axs[1].set_ylabel('true error [kPa]')
    if not any(_has_truth(r) for r in group):
        axs[1].text(0.5, 0.5, 'n/a: a rig has no true pressure', ha='center', va='center', transform=axs[1].transAxes)
    for ax in axs:
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8, loc='upper left', bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0,
                      title='o: max |e|, dashed: mean |e|', title_fontsize=8)
    return fig


def markdown_report(table: str, figures: Sequence[Path], report: Path, notes: Sequence[str] = ()) -> None:
    """A Markdown report: the metrics table, notes, then every figure (paths relative to the report)."""
    lines = ['# pneumatic_arc evaluation', '', table, '']
    lines += [f'- {n}' for n in notes]
    lines.append('')
    for f in figures:
        rel = f.resolve().relative_to(report.resolve().parent) if f.resolve().is_relative_to(
            report.resolve().parent) else f.resolve()
        lines += [f'![{f.stem}]({rel})', '']
    report.write_text('\n'.join(lines))


def sweep_histogram(outcomes: Sequence[Any], path: Path, scenario: str) -> Path:
    """``sweep_histogram_figure`` written to ``path``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    return _save(sweep_histogram_figure(outcomes, scenario), path)


def sweep_histogram_figure(outcomes: Sequence[Any], scenario: str) -> plt.Figure:
    """Histograms of the true peak and mean error of every pair of controllers over a sweep (stable
    runs), the pressure's and, where the runs track a position, the position's: whole plants on the
    count axis, the legend beside the bars."""
    labels = list(dict.fromkeys(o.label for o in outcomes))[::-1]  # the comparator drawn first, under ARC
    motions = {o.motion_controller for o in outcomes}
    position = any(getattr(o, 'true_max_x_m', None) is not None for o in outcomes)
    panels = [('true_max_pa', 'true peak error [kPa]', 1e-3), ('true_mean_pa', 'true mean error [kPa]', 1e-3)]
    if position:
        panels += [('true_max_x_m', 'true peak position error [mm]', 1e3),
                   ('true_mean_x_m', 'true mean position error [mm]', 1e3)]
    fig, axes = plt.subplots(len(panels) // 2, 2, figsize=(10, 4.0 * len(panels) // 2), squeeze=False)
    for ax, (key, title, scale) in zip(axes.ravel(), panels, strict=True):
        for name in labels:
            runs = [o for o in outcomes if o.label == name and o.stable and getattr(o, key) is not None]
            if runs:
                colour = COLOURS.get(runs[0].motion_controller if len(motions) > 1 else runs[0].controller)
                ax.hist([getattr(o, key) * scale for o in runs], bins=15, alpha=0.6, color=colour, label=name.upper())
        ax.set_xlabel(title)
        _count_axis(ax)
    if axes[0, 1].get_legend_handles_labels()[0]:
        axes[0, 1].legend(loc='upper left', bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0)  # beside the bars
    fig.suptitle(f'{scenario}: sweep over drawn plants')
    return fig


def _count_axis(ax: plt.Axes) -> None:
    """A histogram's count axis: plants, whole numbers only."""
    from matplotlib.ticker import MaxNLocator

    ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_ylabel('plants')
    ax.grid(True, alpha=0.3)


def sweep_ratio_figure(ratios: dict[str, np.ndarray], path: Path, plants: int,
                       what: str = 'ARC / PID true peak error') -> Path:
    """One panel per reference of a family: ARC's true peak error over its comparator's (``what``),
    plant by plant (log axis; left of 1 ARC is ahead)."""
    fig, axes = plt.subplots(1, len(ratios), figsize=(4.2 * len(ratios), 3.6), squeeze=False)
    for ax, (name, r) in zip(axes[0], ratios.items(), strict=True):
        finite = r[np.isfinite(r) & (r > 0)]
        bins = np.geomspace(min(0.1, finite.min()), max(2.0, finite.max()), 25) if len(finite) else 10
        ax.hist(finite, bins=bins, color=COLOURS['arc'], alpha=0.8)
        ax.axvline(1.0, color='k', lw=1)
        ax.set_xscale('log')
        ax.set_xlabel(what)
        _count_axis(ax)
        ax.set_title(f'{name}: ahead on {np.mean(r < 1.0):.0%}, median {np.median(r):.2f}', fontsize=9)
    fig.suptitle(f'{what} on {plants} drawn plants, per reference')
    path.parent.mkdir(parents=True, exist_ok=True)
    return _save(fig, path)


def area_map_figure(voltage_v: np.ndarray, charging_m2: np.ndarray, discharging_m2: np.ndarray, fitted: Any,
                    path: Path) -> Path:
    """Measured effective areas per flow path and the fitted strictly monotone map (seed Fig. 2)."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    grid = np.linspace(0.0, 10.0, 801)
    fit_in = [fitted.areas(u)[0] for u in grid]
    fit_out = [fitted.areas(u)[1] for u in grid]
    for ax, scale, unit in ((axes[0], 1e6, 'mm^2'), (axes[1], 1e6, 'mm^2 (log)')):
        ax.plot(voltage_v, charging_m2 * scale, 'o', ms=3, color='tab:blue', label='charging, measured')
        ax.plot(grid, np.asarray(fit_in) * scale, '-', color='tab:blue', label='charging, fitted')
        ax.plot(voltage_v, discharging_m2 * scale, 'o', ms=3, color='tab:orange', label='discharging, measured')
        ax.plot(grid, np.asarray(fit_out) * scale, '-', color='tab:orange', label='discharging, fitted')
        ax.set_xlabel('valve voltage u [V]')
        ax.set_ylabel(f'effective area A_e [{unit}]')
        ax.grid(True, alpha=0.3)
    axes[1].set_yscale('log')
    axes[1].set_ylim(1e-3, 30)
    axes[1].set_xlim(4.0, 6.0)
    axes[1].set_title('closed centre: leakage')
    axes[0].set_title('effective throttling area (seed Fig. 2)')
    axes[0].legend(fontsize=8)
    path.parent.mkdir(parents=True, exist_ok=True)
    return _save(fig, path)


def thermal_figure(tests: list[Any], fits: list[Any], labels: list[str], path: Path) -> Path:
    """Chamber tests at fixed volume: pressure change against R T_s / V_b times the delivered mass,
    with each test's fitted slope a and the adiabatic (k = 1.4) and isothermal (1.0) lines."""
    from pneumatic_arc.control.thermal_identification import isothermal_rise_pa

    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    span = 0.0
    for test, fit, label in zip(tests, fits, labels, strict=True):
        x = isothermal_rise_pa(test) / 1e3
        y = (test.pressure_pa - test.pressure_pa[0]) / 1e3
        span = max(span, float(np.max(np.abs(x))))
        ax.plot(x, y, '.', ms=1.5, label=f'{label}: a = {fit.alpha:.3f}')
    grid = np.array([-span, span])
    for slope, style in ((1.4, 'k--'), (1.0, 'k:')):
        ax.plot(grid, slope * grid, style, lw=1, label=f'a = {slope}')
    ax.set_xlabel('R T_s / V_b * delivered mass [kPa]')
    ax.set_ylabel('pressure change [kPa]')
    ax.set_title('polytropic factor of Eq. (1): chamber tests at fixed volume')
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    path.parent.mkdir(parents=True, exist_ok=True)
    return _save(fig, path)

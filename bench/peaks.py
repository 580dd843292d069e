"""`make peaks`: where the true peak error on the reference scenarios comes from (docs/explanation/noise_and_peaks.md).

Both controllers with their shipped files, in process, each reference scenario on its own seed.
For each run the three largest true errors |p_b - p_bd| after the metrics' start, at least
0.2 s apart, each with what happened in the 50 ms before it (the first that applies):

- ``end stop``: the carriage's true speed changed by more than 20 mm/s and it is still
  (< 5 mm/s) at either end of its stroke; ``carriage stops``: the same away from the end stops;
  ``carriage starts``: it was still and moves; ``carriage changes speed`` otherwise (each dated
  at its largest change of speed from one period to the next);
- ``reference kink``: the reference's dp_bd/dt changed by more than 20 kPa/s (dated at its
  largest change from one period to the next);
- ``-`` otherwise (the noise the loop passes, and what follows a larger event).

With each, the time the true error took to fall below a quarter of the peak (the recovery) and
the mean true error over the 100 ms from the event. Then each run's true peak outside the
100 ms windows after its events (what the peak margin would be if the events were not there),
and both controllers on the same plant without its lines between valves and chambers
(``tube_enabled`` false: each valve at its chamber), to price the line's acoustic mode.
``--plot FILE`` draws the true and estimated errors of both controllers around each
scenario's largest peak.
"""

from __future__ import annotations

import argparse
import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from plant_sim.param_spec import with_overrides
from pneumatic_arc.evaluation.metrics import true_figures
from pneumatic_arc.experiment import runner
from pneumatic_arc.experiment import scenario as scenario_file

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ('step_moving', 'sine_moving')
LOOK_BACK_S = 0.05
"""What happened this long before a peak is its cause."""
WINDOW_S = 0.1
"""An event's aftermath, left out for the peak without events."""
MOVING_M_PER_S, STILL_M_PER_S = 0.02, 0.005
KINK_PA_PER_S = 2e4


@dataclass(frozen=True)
class Peak:
    time_s: float
    error_pa: float
    event: str
    event_time_s: float
    recovery_s: float
    mean_after_pa: float


def event_before(d: dict[str, np.ndarray], i: int, period_s: float, stroke_m: float) -> tuple[str, int]:
    """What happened in the LOOK_BACK_S before period ``i``, and the period it happened at."""
    lo = max(0, i - round(LOOK_BACK_S / period_s))
    v = d['v_true_m_per_s'][lo:i + 1]
    speed = np.abs(v)
    if speed.size > 1 and speed.max() - speed.min() > MOVING_M_PER_S:
        at = lo + int(np.argmax(np.abs(np.diff(v)))) + 1  # the largest change of speed in a period
        if speed[-1] < STILL_M_PER_S:
            x = d['x_true_m'][i]
            return ('end stop' if min(abs(x), abs(stroke_m - x)) < 1e-3 else 'carriage stops'), at
        return ('carriage starts' if speed[0] < STILL_M_PER_S else 'carriage changes speed'), at
    rate = d['dp_b_desired_pa_per_s'][lo:i + 1]
    if rate.size > 1 and rate.max() - rate.min() > KINK_PA_PER_S:
        return 'reference kink', lo + int(np.argmax(np.abs(np.diff(rate)))) + 1
    return '-', i


def peaks(d: dict[str, np.ndarray], sc: scenario_file.Scenario, count: int = 3) -> list[Peak]:
    """The ``count`` largest true errors after the metrics' start, at least 0.2 s apart."""
    t = d['time_s']
    e = d['p_b_true_pa'] - d['p_b_desired_pa']
    start = int(np.searchsorted(t, sc.metrics_start_s))
    order = start + np.argsort(-np.abs(e[start:]), kind='stable')
    picked: list[int] = []
    for i in order:
        if all(abs(t[i] - t[j]) > 0.2 for j in picked):
            picked.append(int(i))
        if len(picked) == count:
            break
    out = []
    for i in picked:
        name, at = event_before(d, i, sc.period_s, sc.plant.stroke_m)
        after = np.nonzero(np.abs(e[i:]) < 0.25 * abs(e[i]))[0]
        recovery = float(t[i + after[0]] - t[i]) if after.size else float('nan')
        stop = min(len(e), at + round(WINDOW_S / sc.period_s))
        out.append(Peak(float(t[i]), float(e[i]), name, float(t[at]), recovery, float(np.mean(np.abs(e[at:stop])))))
    return out


def peak_outside(d: dict[str, np.ndarray], sc: scenario_file.Scenario, events: list[float]) -> float:
    """The true peak [Pa] after the metrics' start outside WINDOW_S after each event time."""
    t = d['time_s']
    keep = t >= sc.metrics_start_s
    for at in events:
        keep &= ~((t >= at) & (t < at + WINDOW_S))
    return float(np.max(np.abs((d['p_b_true_pa'] - d['p_b_desired_pa'])[keep])))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--plot', type=Path, help='PNG: both controllers around each scenario\'s largest peak')
    args = parser.parse_args()
    runs = {}
    for name in SCENARIOS:
        sc = scenario_file.load(ROOT / 'config' / 'scenarios' / f'{name}.yaml')
        for kind in ('arc', 'pid'):
            runs[name, kind] = (sc, runner.run(sc, kind).data)
    print('| scenario | controller | true peak [kPa] | at [s] | what came before it | recovery to a quarter [ms] '
          '| mean true error over the 100 ms from it [kPa] |')
    print('|---|---|---|---|---|---|---|')
    events: dict[str, list[float]] = {name: [] for name in SCENARIOS}
    found = {}
    for (name, kind), (sc, d) in runs.items():
        found[name, kind] = peaks(d, sc)
        for p in found[name, kind]:
            if p.event != '-':
                events[name].append(p.event_time_s)
            print(f'| {name} | {kind.upper()} | {p.error_pa / 1e3:.2f} | {p.time_s:.3f} | {p.event}'
                  f'{f" at {p.event_time_s:.3f} s" if p.event != "-" else ""} | {p.recovery_s * 1e3:.0f} '
                  f'| {p.mean_after_pa / 1e3:.3f} |')
    print()
    for name in SCENARIOS:
        times = sorted({round(x, 3) for x in events[name]})
        merged = [x for k, x in enumerate(times) if k == 0 or x - times[k - 1] > WINDOW_S]
        arc, pid = (abs(found[name, kind][0].error_pa) for kind in ('arc', 'pid'))
        arc_out, pid_out = (peak_outside(runs[name, kind][1], runs[name, kind][0], merged) for kind in ('arc', 'pid'))
        print(f'{name}: true peak ARC {arc / 1e3:.3f} / PID {pid / 1e3:.3f} kPa ({pid / arc:.2f}x); outside the '
              f'{WINDOW_S * 1e3:.0f} ms after {", ".join(f"{x:.3f}" for x in merged) or "no event"} s: ARC '
              f'{arc_out / 1e3:.3f} / PID {pid_out / 1e3:.3f} kPa ({pid_out / arc_out:.2f}x)')
    print()
    print('| scenario | controller | with the lines: true max / mean [kPa], TV [V/s] | without them |')
    print('|---|---|---|---|')
    for (name, kind), (sc, d) in runs.items():
        bare = dataclasses.replace(sc, plant=with_overrides(sc.plant, {'tube_enabled': False}, 'peaks plant'))
        without = true_figures(runner.run(bare, kind).data, bare)
        print(f'| {name} | {kind.upper()} | {true_figures(d, sc).cell()} | {without.cell()} |')
    if args.plot:
        plot(runs, found, args.plot)
    return 0


def plot(runs: dict, found: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(SCENARIOS), 1, figsize=(8, 3.2 * len(SCENARIOS)))
    for ax, name in zip(np.atleast_1d(axes), SCENARIOS, strict=True):
        first = max((found[name, k][0] for k in ('arc', 'pid')), key=lambda p: abs(p.error_pa))
        lo, hi = first.event_time_s - 0.03, first.event_time_s + 0.12
        for kind, colour in (('arc', 'tab:blue'), ('pid', 'tab:red')):
            _, d = runs[name, kind]
            t = d['time_s']
            m = (t >= lo) & (t <= hi)
            ax.plot(t[m], (d['p_b_true_pa'] - d['p_b_desired_pa'])[m] / 1e3, color=colour,
                    label=f'{kind.upper()} true')
            ax.plot(t[m], (d['p_b_estimate_pa'] - d['p_b_desired_pa'])[m] / 1e3, color=colour, ls=':',
                    label=f'{kind.upper()} estimate')
        ax.axvline(first.event_time_s, color='grey', lw=0.8)
        ax.set_title(f'{name}: {first.event} at {first.event_time_s:.3f} s')
        ax.set_xlabel('time [s]')
        ax.set_ylabel('p_b - p_bd [kPa]')
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    print(f'figure: {path}')


if __name__ == '__main__':
    raise SystemExit(main())

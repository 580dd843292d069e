"""Text tables of results beside the seed's Section 4 numbers, and the sensor-noise floor."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from plant_sim.sensors import read_pressure_pa
from pneumatic_arc.evaluation.motion_report import run_label
from pneumatic_arc.experiment.scenario import Scenario

SEED_RESULTS_KPA = {
    ('step_moving', 'arc'): (4.5, 1.1, 1.0),
    ('step_moving', 'pid'): (9.3, 4.0, 2.3),
    ('sine_moving', 'arc'): (3.0, 1.4, None),
    ('sine_moving', 'pid'): (11.0, 7.8, None),
}


def noise_floor_kpa(scenario: Scenario) -> tuple[float, float]:
    """(max, mean) |measured - true| [kPa] of the chamber B sensor alone over the metrics window,
    when the true pressure follows the reference exactly (the best any controller can show)."""
    p = scenario.plant
    rng = np.random.default_rng(scenario.seed)
    ref = scenario.reference()
    start = round(scenario.metrics_start_s * scenario.control_rate_hz)
    errors = []
    for k in range(start, scenario.steps):
        true, _ = ref.sample(k * scenario.period_s)
        noise = float(rng.standard_normal()) if p.sensor_noise_enabled else 0.0
        reading = read_pressure_pa(true, noise, ambient_pa=p.ambient_pressure_pa, noise_std_pa=p.pressure_noise_std_pa,
                                   range_pa=p.pressure_sensor_range_pa, bits=p.pressure_sensor_bits,
                                   quantise=p.sensor_quantisation_enabled)
        errors.append(abs(reading - true))
    e = np.asarray(errors)
    return float(np.max(e)) / 1000.0, float(np.mean(e)) / 1000.0


_NA = object()
"""A value the recording cannot have (the true pressure of a real rig)."""


def _kpa(value: object) -> str:
    if value is _NA:
        return 'n/a'
    return '-' if value is None else f'{float(value) / 1000.0:6.2f}'  # type: ignore[arg-type]


def comparison_table(rows: Sequence[tuple[Scenario, str, dict[str, object]]],
                     labels: Sequence[str] | None = None) -> str:
    """Markdown table: per scenario and controller, measured and true errors, TV, and the seed's rows.

    ``labels`` names each row (default: valve B's controller, with valve A's where it ran in closed loop).
    """
    head = ('| scenario | controller | max [kPa] | mean [kPa] | steady [kPa] | true max [kPa] | true mean [kPa] '
            '| moving max [kPa] | TV(u) [V/s] | seed max / mean / steady [kPa] |')
    lines = [head, '|' + '---|' * 10]
    floors: dict[str, tuple[float, float]] = {}
    names = list(labels) if labels is not None else [run_label(kind, m) for _, kind, m in rows]
    for (scenario, kind, m), label in zip(rows, names, strict=True):
        meas, true, moving = m['measured'], m['true'], m['moving']
        assert isinstance(meas, dict)
        true = true if isinstance(true, dict) else {}  # a real rig: no true pressure, n/a
        seed = SEED_RESULTS_KPA.get((scenario.name, kind))
        seed_text = ' / '.join('-' if v is None else f'{v:g}' for v in seed) if seed else '-'
        moving_max = _kpa(moving['max_abs_error_pa']) if isinstance(moving, dict) else '-'
        tv = m['control_tv_v_per_s']
        lines.append(f'| {scenario.name} | {label} | {_kpa(meas["max_abs_error_pa"])} | '
                     f'{_kpa(meas["mean_abs_error_pa"])} | {_kpa(meas["steady_state_error_pa"])} | '
                     f'{_kpa(true.get("max_abs_error_pa", _NA))} | {_kpa(true.get("mean_abs_error_pa", _NA))} | '
                     f'{moving_max} | '
                     f'{float(tv):6.2f} | {seed_text} |')  # type: ignore[arg-type]
        if scenario.name not in floors:
            floors[scenario.name] = noise_floor_kpa(scenario)
    for name, (peak, mean) in floors.items():
        lines.append(f'| {name} | sensor noise floor | {peak:6.2f} | {mean:6.2f} | - | 0 | 0 | - | - | - |')
    return '\n'.join(lines)

"""The fitted A_e(u) map: strictly monotone, exact inverse, and true to the simulated valve."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from plant_sim import PlantParams, gas, valve
from plant_sim.flow_bench import sweep
from pneumatic_arc.control.area_map import AreaMap, AreaMapError, isotonic_increasing
from pneumatic_arc.control.flow_model import FlowModelParams, path_gain
from pneumatic_arc.control.identification import fit_from_sweep

ROOT = Path(__file__).resolve().parents[1]


def fitted(seed: int = 0) -> AreaMap:
    s = sweep(PlantParams(), np.linspace(0, 10, 201), rng=np.random.default_rng(seed))
    return fit_from_sweep(s.voltage_v, s.charging_flow_kg_s, s.discharging_flow_kg_s,
                          test_pressure_pa=s.test_pressure_pa, ambient_pressure_pa=s.ambient_pressure_pa,
                          temperature_k=s.temperature_k, model=FlowModelParams())


def test_shipped_map_is_strictly_monotone_and_loads() -> None:
    m = AreaMap.load(ROOT / 'config' / 'valve_area_map.yaml')
    assert np.all(np.diff(m.charging_area_m2) > 0) and np.all(np.diff(m.discharging_area_m2) < 0)


def test_inverse_round_trips_across_the_closed_centre() -> None:
    m = fitted()
    c_in, c_out = 0.03, 0.02
    for u in np.linspace(0.01, 9.99, 97):
        a_in, a_out = m.areas(u)
        q = c_in * a_in - c_out * a_out
        back, saturated = m.invert(q, c_in, c_out)
        assert not saturated
        assert back == pytest.approx(u, abs=1e-9)
    assert m.invert(1.0, c_in, c_out) == (10.0, True)
    assert m.invert(-1.0, c_in, c_out) == (0.0, True)


def test_fit_reproduces_the_plant_flow_within_five_percent_on_the_open_range() -> None:
    """Model flow (C_q = 1) with the fitted map against the plant's true flow at the fit condition."""
    p, m, model = PlantParams(), fitted(), FlowModelParams()
    c_ch = gas.choked_flow_constant(287.0, 1.4)
    gain, _ = path_gain(p.supply_pressure_pa, p.ambient_pressure_pa, p.ambient_temperature_k, model)
    args = (p.valve_critical_ratio, p.valve_laminar_ratio, p.valve_cd_at_zero_ratio, p.valve_cd_slope, c_ch)
    t = p.ambient_temperature_k
    for u in np.linspace(5.6, 10.0, 23):
        a_in, _ = valve.path_areas(u, p.valve_max_area_m2, p.valve_leak_area_m2, p.valve_dead_band_v)
        true = gas.orifice_mass_flow(a_in, p.supply_pressure_pa, t, p.ambient_pressure_pa, t, *args)
        assert m.areas(u)[0] * gain == pytest.approx(true, rel=0.05)
    for u in np.linspace(0.0, 4.4, 23):
        _, a_out = valve.path_areas(u, p.valve_max_area_m2, p.valve_leak_area_m2, p.valve_dead_band_v)
        true = gas.orifice_mass_flow(a_out, p.supply_pressure_pa, t, p.ambient_pressure_pa, t, *args)
        assert m.areas(u)[1] * gain == pytest.approx(true, rel=0.05)


def test_away_from_the_fit_the_flow_error_is_one_the_cq_adaptation_can_learn() -> None:
    """The map is fitted at one condition (supply into ambient: choked). At other pressure ratios
    the model's flow function (seed Eq. 2-3) and the valve's differ: the C_q that would make the
    model exact, true / (A_e(u) C_m p_up / sqrt(T)), drifts with p_r. It must be a drift Eq. (4)
    can follow: a quadratic a0 + a1 p_r + a2 p_r^2 within 1 %, with a0 a1 a2 inside ARC's
    projection bounds. Measured: charging into 1.5-5.3 bar the model is 1-14 % high, discharging
    from 1.5-5.5 bar 0-8 % high."""
    from pneumatic_arc.control.arc import ArcParams

    p, m, model = PlantParams(), fitted(), FlowModelParams()
    c_ch = gas.choked_flow_constant(287.0, 1.4)
    args = (p.valve_critical_ratio, p.valve_laminar_ratio, p.valve_cd_at_zero_ratio, p.valve_cd_slope, c_ch)
    t, ps, pa = p.ambient_temperature_k, p.supply_pressure_pa, p.ambient_pressure_pa
    arc = ArcParams()
    lower, upper = arc.vector('cq_lower'), arc.vector('cq_upper')
    chambers = np.linspace(1.5e5, 5.3e5, 20)
    for path, voltages in (('charging', (6.0, 7.5, 10.0)), ('discharging', (4.0, 2.5, 0.0))):
        for u in voltages:
            a_in, a_out = valve.path_areas(u, p.valve_max_area_m2, p.valve_leak_area_m2, p.valve_dead_band_v)
            ratios, cq = [], []
            for pc in chambers:
                up, down, area, fitted_area = ((ps, pc, a_in, m.areas(u)[0]) if path == 'charging'
                                               else (pc, pa, a_out, m.areas(u)[1]))
                true = gas.orifice_mass_flow(area, up, t, down, t, *args)
                gain, pr = path_gain(up, down, t, model)
                ratios.append(pr)
                cq.append(true / (fitted_area * gain))
            pr_a, cq_a = np.asarray(ratios), np.asarray(cq)
            a2, a1, a0 = np.polyfit(pr_a, cq_a, 2)
            residual = np.max(np.abs(np.polyval([a2, a1, a0], pr_a) / cq_a - 1.0))
            assert residual < 0.01, (path, u, residual)
            assert np.all(lower <= [a0, a1, a2]) and np.all([a0, a1, a2] <= upper), (path, u, a0, a1, a2)
            # and the drift is real, not nothing: the model is up to 14 % (charging) / 8 % (discharging) high
            assert 0.05 < 1.0 / np.min(cq_a) - 1.0 < 0.2, (path, u, cq_a)


def test_isotonic_fit_is_the_pooled_mean() -> None:
    assert isotonic_increasing(np.array([1.0, 3.0, 2.0, 4.0])).tolist() == [1.0, 2.5, 2.5, 4.0]


def test_non_monotone_map_is_refused(tmp_path: Path) -> None:
    bad = tmp_path / 'map.yaml'
    bad.write_text('voltage_v: [0, 5, 10]\ncharging_area_m2: [0, 2e-6, 1e-6]\ndischarging_area_m2: [2, 1, 0]\n')
    with pytest.raises(AreaMapError, match='identify-valve'):
        AreaMap.load(bad)
    with pytest.raises(AreaMapError, match='does not exist'):
        AreaMap.load(tmp_path / 'missing.yaml')
    assert math.isfinite(fitted().areas(5.0)[0])

"""The model's dp_b/dt for a held valve voltage (Eq. 1-2) against the flow model written by hand."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from pneumatic_arc.control.area_map import AreaMap
from pneumatic_arc.control.chamber_model import ChamberModel
from pneumatic_arc.control.flow_model import path_gain
from pneumatic_arc.estimation.chamber_rate import ChamberRate
from pneumatic_arc.experiment import config as config_file
from pneumatic_arc.experiment import scenario as scenario_file

ROOT = Path(__file__).resolve().parents[1]


def test_rate_is_eq1_with_the_maps_areas_and_the_piston_term() -> None:
    sc = scenario_file.load(ROOT / 'config' / 'scenarios' / 'step_moving.yaml')
    chamber = ChamberModel.from_plant(sc.plant)
    amap, flow = AreaMap.load(config_file.DEFAULT_AREA_MAP), config_file.flow_model()
    rate = ChamberRate(chamber, amap, flow)
    p_b, p_s, x, v = 3.1e5, 6.0e5, 0.07, 0.12
    t_s = chamber.supply_temperature_k
    volume = chamber.volume_b_m3(x)
    for u in (0.5, 4.2, 5.0, 6.3, 9.5):
        a_in, a_out = amap.areas(u)
        q = flow.alpha_in * a_in * path_gain(p_s, p_b, t_s, flow)[0] - \
            flow.alpha_out * a_out * path_gain(p_b, chamber.ambient_pressure_pa, t_s, flow)[0]
        expected = flow.gas_constant_j_per_kg_k * t_s * q / volume + \
            flow.alpha * p_b * chamber.piston_area_m2 * v / volume
        assert rate(u, p_b, p_s, x, v) == pytest.approx(expected, rel=1e-12)
    # charging above the closed centre, discharging below it, and only the piston's work at rest in between
    assert rate(9.0, p_b, p_s, x, 0.0) > 1e5 > -1e5 > rate(1.0, p_b, p_s, x, 0.0)
    assert rate(math.nan, p_b, p_s, x, v) == 0.0  # no voltage applied yet: no input

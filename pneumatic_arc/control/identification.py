"""Off-line fitting of the effective throttling area A_e(u) from a flow sweep (seed Fig. 2).

Each measured steady flow is divided by the model's flow per unit area at the test condition,
Eq. (2) with the nominal C_q = 1: A_e = q / (C_m(p_r) p_up / sqrt(T)). The points are then made
strictly monotone per path (:func:`pneumatic_arc.control.area_map.fit_area_map`).
"""

from __future__ import annotations

import numpy as np

from pneumatic_arc.control.area_map import AreaMap, fit_area_map
from pneumatic_arc.control.flow_model import FlowModelParams, path_gain


def fit_from_sweep(voltage_v: np.ndarray, charging_flow_kg_s: np.ndarray, discharging_flow_kg_s: np.ndarray, *,
                   test_pressure_pa: float, ambient_pressure_pa: float, temperature_k: float,
                   model: FlowModelParams, source: str = '') -> AreaMap:
    """The strictly monotone A_e(u) map per flow path from a sweep's measured flows."""
    gain, _ = path_gain(test_pressure_pa, ambient_pressure_pa, temperature_k, model)
    a_in = np.asarray(charging_flow_kg_s, dtype=float) / gain
    a_out = np.asarray(discharging_flow_kg_s, dtype=float) / gain
    centre = int(np.argmin(np.abs(np.asarray(voltage_v) - 5.0)))
    leak_floor = max(float(min(a_in[centre], a_out[centre])), 1e-12)
    return fit_area_map(voltage_v, a_in, a_out, leak_floor_m2=leak_floor, source=source)

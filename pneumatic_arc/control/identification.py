"""Off-line fitting of the effective throttling area A_e(u) from a flow sweep (seed Fig. 2).

Each measured steady flow is divided by the model's flow per unit area at the test condition,
Eq. (2) with the nominal C_q = 1: A_e = q / (C_m(p_r) p_up / sqrt(T)). The points are then made
strictly monotone per path (:func:`pneumatic_arc.control.area_map.fit_area_map`).

The spool's play w comes from a sweep up and a sweep down of one path (:func:`play_width`): the
spool rests w/2 behind the command either way, so at equal flow q the two sweeps' voltages differ
by w, v_up(q) - v_down(q) = w.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pneumatic_arc.control.area_map import AreaMap, fit_area_map
from pneumatic_arc.control.flow_model import FlowModelParams, path_gain
from pneumatic_arc.tables import TableError, read_columns_csv, write_columns_csv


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


def play_width(voltage_v: np.ndarray, flow_up_kg_s: np.ndarray, flow_down_kg_s: np.ndarray) -> float:
    """The spool's play [V] (module docstring): the median over the down sweep's points of
    v_up(q) - v, with v_up(q) interpolated on the up sweep, over flows between 10 % and 90 % of
    the largest (where the path is open, away from leakage and from full opening)."""
    u = np.asarray(voltage_v, dtype=float)
    up, down = np.asarray(flow_up_kg_s, dtype=float), np.asarray(flow_down_kg_s, dtype=float)
    top = float(max(up.max(), down.max()))
    order = np.argsort(up)
    inside = (down > 0.1 * top) & (down < 0.9 * top)
    if top <= 0.0 or np.count_nonzero(inside) < 5:
        msg = 'play test: needs at least 5 points with the path between 10 % and 90 % of its largest flow.'
        raise ValueError(msg)
    return float(np.median(np.interp(down[inside], up[order], u[order]) - u[inside]))


SWEEP_COLUMNS = ('voltage_v', 'charging_flow_kg_s', 'discharging_flow_kg_s')
PLAY_COLUMNS = ('voltage_v', 'charging_flow_up_kg_s', 'charging_flow_down_kg_s')


class SweepFileError(TableError):
    """A flow-sweep CSV a user supplied is unusable; the message names the file and line."""


def read_sweep_csv(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A measured flow sweep: header ``voltage_v,charging_flow_kg_s,discharging_flow_kg_s``, one row per voltage."""
    return _read_flows(path, SWEEP_COLUMNS, 3)


def write_sweep_csv(path: Path, voltage_v: np.ndarray, charging: np.ndarray, discharging: np.ndarray) -> None:
    """The sweep in the format :func:`read_sweep_csv` reads."""
    write_columns_csv(path, dict(zip(SWEEP_COLUMNS, (voltage_v, charging, discharging), strict=True)))


def read_play_csv(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A measured play test: header ``voltage_v,charging_flow_up_kg_s,charging_flow_down_kg_s``."""
    return _read_flows(path, PLAY_COLUMNS, 5)


def _read_flows(path: Path, columns: tuple[str, ...], rows: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Voltages and two non-negative mass flows, at least ``rows`` rows, voltages rising strictly in 0..10 V."""
    try:
        data = read_columns_csv(path, columns, row_hint='a voltage and two non-negative mass flows',
                                row_ok=lambda row: row[1] >= 0 and row[2] >= 0)
    except TableError as exc:
        raise SweepFileError(str(exc)) from None
    if len(data) < rows or np.any(np.diff(data[:, 0]) <= 0) or data[0, 0] < 0 or data[-1, 0] > 10:
        msg = f'{path}: needs at least {rows} rows with voltages rising strictly within 0..10 V.'
        raise SweepFileError(msg)
    return data[:, 0].copy(), data[:, 1].copy(), data[:, 2].copy()


def write_play_csv(path: Path, voltage_v: np.ndarray, flow_up: np.ndarray, flow_down: np.ndarray) -> None:
    """The play test in the format :func:`read_play_csv` reads."""
    write_columns_csv(path, dict(zip(PLAY_COLUMNS, (voltage_v, flow_up, flow_down), strict=True)))

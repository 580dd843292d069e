"""Read a recorded session into numpy arrays (the columns of the in-process runner).

Evaluation never sees a message object: this module is the only reader. Rows are control
periods k = stamp / period; a column a bag lacks (the simulator's hidden states it does not
publish) is NaN. A bag cut short by a crash is read up to where it ends.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.rosbag2.errors import ReaderError
from rosbags.typesys import Stores, get_typestore

from pneumatic_arc.bag.writer import BagError

# (topic, field path, column)
FIELDS: tuple[tuple[str, str, str], ...] = (
    ('/chamber_b/pressure', 'fluid_pressure', 'p_b_measured_pa'),
    ('/chamber_b/pressure_true', 'fluid_pressure', 'p_b_true_pa'),
    ('/chamber_a/pressure', 'fluid_pressure', 'p_a_measured_pa'),
    ('/supply/pressure', 'fluid_pressure', 'p_s_measured_pa'),
    ('/chamber_b/pressure_estimate', 'pressure_pa', 'p_b_estimate_pa'),
    ('/chamber_b/pressure_estimate', 'rate_pa_per_s', 'dp_b_estimate_pa_per_s'),
    ('/chamber_b/pressure_estimate', 'innovation_pa', 'innovation_b_pa'),
    ('/supply/pressure_estimate', 'pressure_pa', 'p_s_estimate_pa'),
    ('/chamber_b/pressure_reference', 'pressure_pa', 'p_b_desired_pa'),
    ('/chamber_b/pressure_reference', 'rate_pa_per_s', 'dp_b_desired_pa_per_s'),
    ('/cylinder/state', 'position_m', 'x_measured_m'),
    ('/cylinder/state', 'velocity_m_per_s', 'v_measured_m_per_s'),
    ('/cylinder/state_true', 'position_m', 'x_true_m'),
    ('/cylinder/state_true', 'velocity_m_per_s', 'v_true_m_per_s'),
    ('/cylinder/position_reference', 'position_m', 'x_desired_m'),
    ('/valve_a/command', 'voltage_v', 'u_a_v'),
    ('/valve_b/command', 'voltage_v', 'u_b_v'),
    ('/valve_b/command', 'saturated', 'saturated'),
    ('/arc/state', 'q_md_kg_per_s', 'q_md_kg_per_s'),
    ('/arc/state', 'q_mda_kg_per_s', 'q_mda_kg_per_s'),
    ('/arc/state', 'q_mds1_kg_per_s', 'q_mds1_kg_per_s'),
    ('/arc/state', 'q_mds2_kg_per_s', 'q_mds2_kg_per_s'),
    ('/arc/state', 'd_p0_hat_pa_per_s', 'd_p0_hat_pa_per_s'),
    ('/arc/state', 'cq_charging.0', 'cq_in_a0'), ('/arc/state', 'cq_charging.1', 'cq_in_a1'),
    ('/arc/state', 'cq_charging.2', 'cq_in_a2'), ('/arc/state', 'cq_discharging.0', 'cq_out_a0'),
    ('/arc/state', 'cq_discharging.1', 'cq_out_a1'), ('/arc/state', 'cq_discharging.2', 'cq_out_a2'),
    ('/pid/state', 'p_term_v', 'pid_p_v'), ('/pid/state', 'i_term_v', 'pid_i_v'), ('/pid/state', 'd_term_v', 'pid_d_v'),
)
REQUIRED = ('/chamber_b/pressure', '/chamber_b/pressure_reference', '/valve_b/command')


@dataclass
class Recording:
    """A bag as arrays, with what the recorder stored beside the data."""

    path: Path
    data: dict[str, np.ndarray]
    custom_data: dict[str, str]
    partial: bool


def _value(msg: Any, field: str) -> float:
    name, _, index = field.partition('.')
    value = getattr(msg, name)
    return float(value[int(index)]) if index else float(value)


def read(path: Path, *, period_s: float | None = None) -> Recording:
    """All recorded series of a session bag; raises BagError for what is not a usable bag."""
    if not path.exists():
        msg = f'{path}: no such bag.'
        raise BagError(msg)
    try:
        with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
            storage = getattr(reader.readers[0], 'storage', None)
            metadata = getattr(storage, 'metadata', None)
            custom = dict(getattr(metadata, 'custom', None) or {})
            topics = {c.topic for c in reader.connections}
            missing = [t for t in REQUIRED if t not in topics]
            if missing:
                msg = f'{path}: not a pneumatic_arc session bag; missing topics {", ".join(missing)}.'
                raise BagError(msg)
            rate = float(custom.get('control_rate_hz', 0.0)) or (1.0 / period_s if period_s else 1000.0)
            period_ns = round(1e9 / rate)
            wanted = {t for t, _, _ in FIELDS}
            rows: dict[str, dict[int, float]] = {col: {} for _, _, col in FIELDS}
            by_topic: dict[str, list[tuple[str, str]]] = {}
            for topic, field, col in FIELDS:
                by_topic.setdefault(topic, []).append((field, col))
            connections = [c for c in reader.connections if c.topic in wanted]
            for connection, _t, raw in reader.messages(connections=connections):
                message: Any = reader.deserialize(raw, connection.msgtype)
                stamp = message.header.stamp
                k = round((stamp.sec * 1_000_000_000 + stamp.nanosec) / period_ns)
                for field, col in by_topic[connection.topic]:
                    rows[col][k] = _value(message, field)
    except (ReaderError, AnyReaderError, FileNotFoundError, OSError) as exc:
        msg = f'{path}: not a readable bag ({exc}).'
        raise BagError(msg) from None
    steps = max((max(v) + 1 for v in rows.values() if v), default=0)
    data = {'time_s': np.arange(steps) * period_ns / 1e9}
    for col, values in rows.items():
        arr = np.full(steps, np.nan)
        if values:
            idx = np.fromiter(values.keys(), dtype=int)
            arr[idx] = np.fromiter(values.values(), dtype=float)
        data[col] = arr
    expected = int(custom.get('steps', steps) or steps)
    return Recording(path, data, custom, partial=steps < expected)

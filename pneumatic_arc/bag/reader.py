"""Read a recorded session into numpy arrays (the columns of the in-process runner).

Evaluation never sees a message object: this module is the only reader. Rows are control
periods k = stamp / period; a column a bag lacks (the simulator's hidden states it does not
publish) is NaN. A bag cut short by a crash is read up to where it ends. Beside the columns, the
parameter events the bag holds come as plain values (:mod:`pneumatic_arc.bag.parameter_events`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.rosbag2.errors import ReaderError
from rosbags.typesys import Stores, get_typestore

from pneumatic_arc.bag import parameter_events
from pneumatic_arc.bag.parameter_events import ParameterUpdate
from pneumatic_arc.bag.topics import PARAMETER_EVENTS
from pneumatic_arc.bag.writer import BagError
from pneumatic_arc.cdr import batch_points, cdr_offsets, msg_fields
from pneumatic_arc.control import registry

# (topic, field path, column): the layout of rig/sample, one message per period for each stream
FIELDS: tuple[tuple[str, str, str], ...] = (
    ('/rig/sample', 'pressure_b_pa', 'p_b_measured_pa'),
    ('/rig/sample', 'pressure_a_pa', 'p_a_measured_pa'),
    ('/rig/sample', 'supply_pressure_pa', 'p_s_measured_pa'),
    ('/rig/sample', 'position_m', 'x_measured_m'),
    ('/rig/sample', 'velocity_m_per_s', 'v_measured_m_per_s'),
    ('/rig/sample', 'status', 'rig_status'),
    ('/rig/sample', 'valve_a_applied_v', 'u_a_applied_v'),
    ('/rig/sample', 'valve_b_applied_v', 'u_b_applied_v'),
    ('/rig/truth', 'pressure_b_pa', 'p_b_true_pa'),
    ('/rig/truth', 'pressure_a_pa', 'p_a_true_pa'),
    ('/rig/truth', 'supply_pressure_pa', 'p_s_true_pa'),
    ('/rig/truth', 'position_m', 'x_true_m'),
    ('/rig/truth', 'velocity_m_per_s', 'v_true_m_per_s'),
    ('/rig/truth', 'temperature_b_k', 'temperature_b_k'),
    ('/estimator/pressures', 'chamber_b.pressure_pa', 'p_b_estimate_pa'),
    ('/estimator/pressures', 'chamber_b.rate_pa_per_s', 'dp_b_estimate_pa_per_s'),
    ('/estimator/pressures', 'chamber_b.innovation_pa', 'innovation_b_pa'),
    ('/estimator/pressures', 'supply.pressure_pa', 'p_s_estimate_pa'),
    ('/estimator/pressures', 'chamber_a.pressure_pa', 'p_a_estimate_pa'),
    ('/estimator/pressures', 'chamber_a.rate_pa_per_s', 'dp_a_estimate_pa_per_s'),
    ('/estimator/pressures', 'position_estimate_m', 'x_estimate_m'),
    ('/estimator/pressures', 'velocity_estimate_m_per_s', 'v_estimate_m_per_s'),
    ('/estimator/pressures', 'acceleration_estimate_m_per_s2', 'a_estimate_m_per_s2'),
    ('/valve_a/command', 'voltage_v', 'u_a_v'),
    ('/valve_a/command', 'saturated', 'saturated_a'),
    ('/valve_b/command', 'voltage_v', 'u_b_v'),
    ('/valve_b/command', 'saturated', 'saturated'),
    # every controller's state, as the registry lays it out
    *((spec.state_topic, field, column) for spec in registry.REGISTRY.values() for field, column in spec.state_columns),
)
PREVIEW_TOPIC = '/reference/preview'
PREVIEW_COLUMNS = (('pressure_pa', 'p_b_desired_pa'), ('rate_pa_per_s', 'dp_b_desired_pa_per_s'),
                   ('position_m', 'x_desired_m'))
"""The reference arrives as previews: each point lands on its period, a newer preview wins."""
REQUIRED = ('/rig/sample', PREVIEW_TOPIC, '/valve_b/command')
OLD_LAYOUT_TOPICS = ('/chamber_b/pressure', '/chamber_b/pressure_reference')
"""Bags of pneumatic_arc 0.1 (one topic per sensor and a reference message per period)."""


@dataclass
class Recording:
    """A bag as arrays, with what the recorder stored beside the data."""

    path: Path
    data: dict[str, np.ndarray]
    custom_data: dict[str, str]
    partial: bool
    missing_periods: int = 0
    """Control periods inside the recording without a valve B command (a damaged bag has some)."""
    unreadable_messages: int = 0
    """Messages the metadata counts that could not be read, or whose stamp disagrees with their bag
    time (damage inside the file); left out of ``data``."""
    parameter_updates: list[ParameterUpdate] = field(default_factory=list)
    """What ``/parameter_events`` recorded, at bag time (none in bags from before it was recorded)."""
    unsampled_periods: int = 0
    """Those of ``missing_periods`` without a ``/rig/sample`` either: periods the rig never sampled (in
    real time, the bridge's overruns); the rest are samples no valve B command answered."""


def _value(msg: Any, field: str) -> float:
    value = msg
    for part in field.split('.'):
        value = value[int(part)] if part.isdigit() else getattr(value, part)
    return float(value)


def _columnar(raws: list[bytes], msgtype: str) -> tuple[np.ndarray, dict[str, np.ndarray]] | None:
    """Stamps [ns] and every field of same-length messages straight from the CDR bytes, or None."""
    fields = msg_fields(msgtype)
    if fields is None or not raws or len({len(r) for r in raws}) != 1 or raws[0][:2] != b'\x00\x01':
        return None
    block = np.frombuffer(b''.join(raws), dtype=np.uint8).reshape(len(raws), len(raws[0]))
    frame_id_length = int(np.frombuffer(raws[0][12:16], dtype='<u4')[0])
    offsets = cdr_offsets(fields, frame_id_length)
    end = max(offset + np.dtype(dtype).itemsize * count for offset, dtype, count in offsets.values())
    if len(raws[0]) != end:
        return None  # another layout of the type (a bag of an older version): read with the bag's own definition
    sec = block[:, 4:8].copy().view('<i4')[:, 0].astype(np.int64)
    nanosec = block[:, 8:12].copy().view('<u4')[:, 0].astype(np.int64)
    columns = {}
    for name, (offset, dtype, count) in offsets.items():
        width = np.dtype(dtype).itemsize
        values = block[:, offset:offset + width * count].copy().view(dtype).astype(float)
        for i in range(count):
            columns[name if count == 1 else f'{name}.{i}'] = values[:, i]
    return sec * 1_000_000_000 + nanosec, columns


def _unbatched(stamps: np.ndarray, values: dict[str, np.ndarray], field: str,
               points: int) -> tuple[np.ndarray, np.ndarray]:
    """A batched topic's field, point by point: (stamps [ns], values) of every valid point.

    Point i of a message lies at its stamp + i * period_ns; a field ``name.j`` is component j of an
    array field holding several values a point (ArcState's C_q: point i's a_j at index 3i + j).
    """
    count, period = values['count'].astype(int), values['period_ns'].astype(np.int64)
    base, _, component = field.partition('.')
    j = int(component) if component else 0
    width = max(1, sum(1 for name in values if name.partition('.')[0] == base) // points)
    ok = [count > i for i in range(points)]
    return (np.concatenate([stamps[ok[i]] + i * period[ok[i]] for i in range(points)]),
            np.concatenate([values[f'{base}.{i * width + j}'][ok[i]] for i in range(points)]))


def _object_points(objects: list[Any], stamps: np.ndarray, field: str,
                   points: int) -> tuple[np.ndarray, np.ndarray]:
    """The same from deserialized messages: batched ones (with ``count``) or one a period (older bags)."""
    if not objects or not hasattr(objects[0], 'count'):
        return stamps, np.array([_value(o, field) for o in objects], dtype=float)
    base, _, component = field.partition('.')
    j = int(component) if component else 0
    out_stamps: list[int] = []
    out_values: list[float] = []
    for o, ns in zip(objects, stamps, strict=True):
        array = np.asarray(getattr(o, base), dtype=float)
        width = max(1, len(array) // points)
        for i in range(int(o.count)):
            out_stamps.append(int(ns) + i * int(o.period_ns))
            out_values.append(float(array[i * width + j]))
    return np.array(out_stamps, dtype=np.int64), np.array(out_values, dtype=float)


def _repair_advice(path: Path) -> str:
    """What ``bag repair`` would recover of the unreadable bag at ``path`` ('' if it cannot help)."""
    from pneumatic_arc.bag.repair import advice

    try:
        return advice(path)
    except OSError:
        return ''


def _decode_topic(reader: Any, msgtype: str, messages: list[bytes], log_times: list[int],
                  wanted: list[tuple[str, str]], fast: bool) -> tuple[dict[str, tuple[np.ndarray, np.ndarray]], int]:
    """The columns ``wanted`` ((field, column) pairs) of one topic's messages, and how many of them
    were damaged in the file (left out)."""
    decoded = _columnar(messages, msgtype) if fast else None
    points = batch_points(msgtype)
    objects: list[Any] = []
    if decoded is not None:
        stamps, values = decoded
    else:
        objects = [reader.deserialize(r, msgtype) for r in messages]
        stamps = np.array([o.header.stamp.sec * 1_000_000_000 + o.header.stamp.nanosec for o in objects],
                          dtype=np.int64)
    # bag time is the header stamp: a message whose stamp disagrees was damaged in the file
    # (a chunk without a checksum reads back whatever overwrote it); it is left out, not placed
    intact = stamps == np.asarray(log_times, dtype=np.int64)
    if decoded is None:
        objects = [o for o, ok in zip(objects, intact, strict=True) if ok]
    elif points is not None:
        values = {k: v[intact] for k, v in values.items()}
    columns: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for name, col in wanted:
        if decoded is None:
            if objects and not hasattr(objects[0], name.partition('.')[0]):
                continue  # a field added since the bag's version: its column stays NaN
            columns[col] = _object_points(objects, stamps[intact], name, points or 1)
        elif points is not None:
            columns[col] = _unbatched(stamps[intact], values, name, points)
        else:
            columns[col] = (stamps[intact], values[name][intact])
    return columns, int(np.sum(~intact))


def _lay_previews(data: dict[str, np.ndarray], previews: list[Any], log_times: list[int], period_ns: int) -> int:
    """Each preview's points on their periods (a newer preview replaces what older ones said from its
    first point on); returns the previews damaged in the file (left out)."""
    steps = len(data['time_s'])
    damaged = 0
    for _field, col in PREVIEW_COLUMNS:
        data[col] = np.full(steps, np.nan)
    for preview, log_time in zip(previews, log_times, strict=True):
        start_ns = preview.header.stamp.sec * 1_000_000_000 + preview.header.stamp.nanosec
        if start_ns != log_time:
            damaged += 1  # as in _decode_topic
            continue
        first = round(start_ns / period_ns)
        for name, col in PREVIEW_COLUMNS:
            values_ahead = np.asarray(getattr(preview, name), dtype=float)[:max(0, steps - first)]
            data[col][first:] = np.nan
            data[col][first:first + len(values_ahead)] = values_ahead
    return damaged


def _check_topics(path: Path, topics: set[str]) -> None:
    if '/rig/sample' not in topics and all(t in topics for t in OLD_LAYOUT_TOPICS):
        msg = (f'{path} is of the old layout (one topic per sensor, pneumatic_arc 0.1); '
               'evaluate it with that version, or record the session again.')
        raise BagError(msg)
    missing = [t for t in REQUIRED if t not in topics]
    if missing:
        msg = f'{path}: not a pneumatic_arc session bag; missing topics {", ".join(missing)}.'
        raise BagError(msg)


def read(path: Path, *, period_s: float | None = None, fast: bool = True) -> Recording:
    """All recorded series of a session bag; raises BagError for what is not a usable bag.

    The graph's messages are fixed-size, so each topic is decoded column-wise from its CDR bytes
    (``fast``); a topic whose messages differ in size is deserialized message by message.
    """
    if not path.exists():
        msg = f'{path}: no such bag.'
        raise BagError(msg)
    try:
        with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
            storage = getattr(reader.readers[0], 'storage', None)
            custom = dict(getattr(getattr(storage, 'metadata', None), 'custom', None) or {})
            _check_topics(path, {c.topic for c in reader.connections})
            rate = float(custom.get('control_rate_hz', 0.0)) or (1.0 / period_s if period_s else 1000.0)
            period_ns = round(1e9 / rate)
            wanted = {t for t, _, _ in FIELDS} | {PREVIEW_TOPIC, PARAMETER_EVENTS}
            by_topic: dict[str, list[tuple[str, str]]] = {}
            for topic, name, col in FIELDS:
                by_topic.setdefault(topic, []).append((name, col))
            connections = [c for c in reader.connections if c.topic in wanted]
            types = {c.topic: c.msgtype for c in connections}
            raws: dict[str, list[bytes]] = {t: [] for t in types}
            log_times: dict[str, list[int]] = {t: [] for t in types}
            for connection, log_time, raw in reader.messages(connections=connections):
                raws[connection.topic].append(bytes(raw))
                log_times[connection.topic].append(log_time)
            declared = sum(int(getattr(c, 'msgcount', 0) or 0) for c in connections)
            unreadable = max(0, declared - sum(len(r) for r in raws.values()))
            previews = [reader.deserialize(r, types[PREVIEW_TOPIC]) for r in raws.pop(PREVIEW_TOPIC, [])]
            preview_times = log_times.pop(PREVIEW_TOPIC, [])
            events = [reader.deserialize(r, types[PARAMETER_EVENTS]) for r in raws.pop(PARAMETER_EVENTS, [])]
            updates = parameter_events.updates(events, log_times.pop(PARAMETER_EVENTS, []))
            columns: dict[str, tuple[np.ndarray, np.ndarray]] = {}
            inconsistent = 0
            for topic, messages in raws.items():
                if not messages:  # a topic that is there but empty fills no column (two states share some)
                    continue
                got, damaged = _decode_topic(reader, types[topic], messages, log_times[topic], by_topic[topic], fast)
                columns.update(got)
                inconsistent += damaged
    except BagError:
        raise
    except (ReaderError, AnyReaderError, FileNotFoundError, OSError) as exc:
        msg = f'{path}: not a readable bag ({str(exc).rstrip(".")}).{_repair_advice(path)}'
        raise BagError(msg) from None
    except Exception as exc:  # a corrupt file makes the MCAP and CDR readers fail in many ways
        msg = f'{path}: the bag is corrupt ({type(exc).__name__}: {str(exc).rstrip(".")}).{_repair_advice(path)}'
        raise BagError(msg) from None
    steps = max((int(np.max(np.rint(st / period_ns))) + 1 for st, _ in columns.values() if len(st)), default=0)
    data = {'time_s': np.arange(steps) * period_ns / 1e9}
    for _topic, _field, col in FIELDS:
        arr = np.full(steps, np.nan)
        if col in columns:
            col_stamps, col_values = columns[col]
            arr[np.rint(col_stamps / period_ns).astype(int)] = col_values
        data[col] = arr
    inconsistent += _lay_previews(data, previews, preview_times, period_ns)
    expected = int(custom.get('steps', steps) or steps)
    # periods without a valve B command before the last one recorded (a cut-off tail is 'partial', not a gap)
    commanded = np.nonzero(np.isfinite(data['u_b_v']))[0] if steps else np.zeros(0, dtype=int)
    window = slice(0, commanded[-1]) if len(commanded) else slice(0, 0)
    gaps = int(np.sum(np.isnan(data['u_b_v'][window])))
    unsampled = int(np.sum(np.isnan(data['u_b_v'][window]) & np.isnan(data['rig_status'][window])))
    # a session stopped by a signal is partial even where its last period made it in (the recorder says so)
    stopped = custom.get('session_end') == 'stopped'
    return Recording(path, data, custom, partial=steps < expected or stopped, missing_periods=gaps,
                     unreadable_messages=unreadable + inconsistent, parameter_updates=updates,
                     unsampled_periods=unsampled)

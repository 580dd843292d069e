"""Bags of the previous layouts read the same.

0.2 had one rig/truth and one controller state a period (they now travel ten periods to a
message, nodes/batches.py); 0.2 and 0.3 had estimates without the sample's readings passed on;
0.2-0.4 had samples without the voltages the rig applied. A session's bag is rewritten here in
that layout with rosbags (the old message definitions below: one message a point, the estimates
and the samples without the fields added since, the other topics copied as they are), and both
bags must give the same columns, decoded either way.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
from graph_support import needs_install
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from pneumatic_arc.bag import reader as bag_reader
from pneumatic_arc.bag.writer import typestore
from pneumatic_arc.experiment import scenario, session

OLD = {  # pneumatic_arc_msgs 0.2.0, as recorded into the bags of that version (the estimates also 0.3.0's,
    # the sample also 0.3.0's and 0.4.0's)
    'RigSample': 'std_msgs/Header header\nfloat64 pressure_a_pa\nfloat64 pressure_b_pa\nfloat64 supply_pressure_pa\n'
                 'float64 pressure_variance_pa2\nfloat64 position_m\nfloat64 velocity_m_per_s\nuint32 status\n',
    'RigTruth': 'std_msgs/Header header\nfloat64 pressure_a_pa\nfloat64 pressure_b_pa\nfloat64 supply_pressure_pa\n'
                'float64 position_m\nfloat64 velocity_m_per_s\nfloat64 temperature_b_k\n',
    'PidState': 'std_msgs/Header header\nfloat64 error_pa\nfloat64 p_term_v\nfloat64 i_term_v\nfloat64 d_term_v\n'
                'float64 voltage_v\nbool saturated\n',
    'ChannelEstimate': 'float64 pressure_pa\nfloat64 rate_pa_per_s\nfloat64[4] covariance\nfloat64 innovation_pa\n',
    'PressureEstimates': 'std_msgs/Header header\npneumatic_arc_msgs/ChannelEstimate chamber_b\n'
                         'pneumatic_arc_msgs/ChannelEstimate supply\nuint32 rejected\n',
}
BATCHED = {'/rig/truth': 'RigTruth', '/pid/state': 'PidState'}
RESHAPED = {'/estimator/pressures': 'PressureEstimates', '/rig/sample': 'RigSample'}
"""Topics whose old type has fewer fields: the old message takes the fields it has."""
ADDED_SINCE = ('u_a_applied_v', 'u_b_applied_v', 'p_a_estimate_pa', 'dp_a_estimate_pa_per_s', 'x_estimate_m',
               'v_estimate_m_per_s', 'a_estimate_m_per_s2')
"""Columns of fields the old layout does not have (the voltages the rig applied, 0.5; the estimates of chamber A
and the carriage)."""


def _rewrite_in_the_old_layout(new: Path, old: Path) -> None:
    store_new = typestore()
    store_old = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for name, text in OLD.items():
        types.update(get_types_from_msg(text, f'pneumatic_arc_msgs/msg/{name}'))
    store_old.register(types)
    with AnyReader([new], default_typestore=store_new) as r:
        bag: Any = r.readers[0]
        custom = dict(bag.storage.metadata.custom or {})
        writer = Writer(old, version=9, storage_plugin=StoragePlugin.MCAP)
        writer.open()
        connections = {}
        for c in r.connections:
            store = store_old if c.topic in BATCHED or c.topic in RESHAPED else store_new
            connections[c.topic] = writer.add_connection(c.topic, c.msgtype, typestore=store)
        for key, value in custom.items():
            writer.set_custom_data(key, value)
        for c, t, raw in r.messages():
            if c.topic in RESHAPED:
                msg: Any = r.deserialize(raw, c.msgtype)
                cls: Any = store_old.types[c.msgtype]
                kept = {f.name: getattr(msg, f.name) for f in dataclasses.fields(cls) if not f.name.startswith('__')}
                writer.write(connections[c.topic], t, store_old.serialize_cdr(cls(**kept), c.msgtype))
                continue
            if c.topic not in BATCHED:
                writer.write(connections[c.topic], t, raw)
                continue
            msg = r.deserialize(raw, c.msgtype)
            cls = store_old.types[c.msgtype]
            header_cls = store_old.types['std_msgs/msg/Header']
            time_cls = store_old.types['builtin_interfaces/msg/Time']
            for i in range(msg.count):
                ns = t + i * msg.period_ns
                header = header_cls(stamp=time_cls(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000), frame_id='')
                names = [f.name for f in dataclasses.fields(cls) if f.name != 'header' and not f.name.startswith('__')]
                fields = {f: (bool if f == 'saturated' else float)(getattr(msg, f)[i]) for f in names}
                point = cls(header=header, **fields)
                writer.write(connections[c.topic], ns, store_old.serialize_cdr(point, c.msgtype))
        writer.close()


@needs_install
def test_a_bag_of_the_previous_layout_reads_the_same(short_scenario: scenario.Scenario, tmp_path: Path) -> None:
    result = session.run_session(short_scenario, 'pid', tmp_path / 'new', compose=True, quiet=True)
    _rewrite_in_the_old_layout(result.bag, tmp_path / 'old')
    new = bag_reader.read(result.bag)
    assert np.isfinite(new.data['p_b_true_pa']).all() and np.isfinite(new.data['pid_i_v']).all()
    for fast in (True, False):
        old = bag_reader.read(tmp_path / 'old', fast=fast)
        assert old.data.keys() == new.data.keys()
        for name in new.data:
            if name in ADDED_SINCE:  # not in the old layout: no value, not a wrong one
                assert np.isfinite(new.data[name][1:]).all() and np.isnan(old.data[name]).all(), name
                continue
            np.testing.assert_array_equal(old.data[name], new.data[name], err_msg=name)

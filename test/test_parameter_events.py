"""/parameter_events in the bag: placed at session time and read back as plain values."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from bag_support import PERIOD_NS, session_writer

from pneumatic_arc.bag import reader
from pneumatic_arc.bag.event_time import EventTimes, event_origin
from pneumatic_arc.bag.writer import typestore

WALL_NS = 1_790_000_000 * 10**9
"""A node's wall clock somewhere in 2026."""


def event_cdr(node: str, stamp_ns: int, *, changed: dict[str, Any] | None = None,
              declared: dict[str, Any] | None = None, deleted: tuple[str, ...] = ()) -> bytes:
    """A serialized rcl_interfaces/ParameterEvent as a node publishes it."""
    store = typestore()
    t = store.types
    kinds = {bool: (1, 'bool_value'), int: (2, 'integer_value'), float: (3, 'double_value'), str: (4, 'string_value')}

    def parameter(name: str, value: Any) -> Any:
        fields: dict[str, Any] = {'type': 0, 'bool_value': False, 'integer_value': 0, 'double_value': 0.0,
                                  'string_value': '', 'byte_array_value': np.zeros(0, np.uint8),
                                  'bool_array_value': np.zeros(0, bool), 'integer_array_value': np.zeros(0, np.int64),
                                  'double_array_value': np.zeros(0, float), 'string_array_value': []}
        if isinstance(value, list):
            fields.update(type=8, double_array_value=np.asarray(value, dtype=float))
        elif value is not None:
            code, field = kinds[type(value)]
            fields.update({'type': code, field: value})
        return t['rcl_interfaces/msg/Parameter'](name=name, value=t['rcl_interfaces/msg/ParameterValue'](**fields))

    msg = t['rcl_interfaces/msg/ParameterEvent'](
        stamp=t['builtin_interfaces/msg/Time'](sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9), node=node,
        new_parameters=[parameter(k, v) for k, v in (declared or {}).items()],
        changed_parameters=[parameter(k, v) for k, v in (changed or {}).items()],
        deleted_parameters=[parameter(k, None) for k in deleted])
    return bytes(store.serialize_cdr(msg, 'rcl_interfaces/msg/ParameterEvent'))


def test_an_event_goes_to_the_first_period_its_node_published_after_it() -> None:
    times = EventTimes(PERIOD_NS)
    command, estimates = '/valve_b/command', '/estimator/pressures'
    sent_ns = {k: WALL_NS + k * 300_000 for k in range(20)}  # the controller's commands, 0.3 ms apart on its clock
    for k in range(5):
        assert times.sent(command, k * PERIOD_NS, sent_ns[k]) == []
    # set between command 4 and 5, heard before command 5 (the usual order): it waits for command 5
    early = event_cdr('/arc_node', sent_ns[4] + 1000, changed={'k_p_per_s': 80.0})
    assert event_origin(early) == (sent_ns[4] + 1000, '/arc_node')
    assert times.arrived(early, [command]) == []
    assert times.sent(estimates, 5 * PERIOD_NS, sent_ns[5]) == []  # another node's message places nothing
    assert times.sent(command, 5 * PERIOD_NS, sent_ns[5]) == [(5 * PERIOD_NS, early)]
    # heard late, after commands 6..9 were recorded: placed at once, at the first command after its stamp
    for k in range(6, 10):
        times.sent(command, k * PERIOD_NS, sent_ns[k])
    late = event_cdr('/arc_node', sent_ns[7] + 5, changed={'k_s1_pa_per_s': 1e5})
    assert times.arrived(late, [command]) == [(8 * PERIOD_NS, late)]
    # a node without a timing topic (ros2 param on the recorder itself): the newest period recorded
    assert times.arrived(event_cdr('/recorder_node', WALL_NS, changed={'x': 1}), []) == [
        (9 * PERIOD_NS, event_cdr('/recorder_node', WALL_NS, changed={'x': 1}))]
    # a node on sim time stamps session time: taken as it is
    sim = event_cdr('/arc_node', 3 * PERIOD_NS, changed={'eta_pa': 50.0})
    assert times.arrived(sim, [command]) == [(3 * PERIOD_NS, sim)]
    # the session ends before the node publishes again: one period after its last message
    last = event_cdr('/arc_node', sent_ns[9] + 1, changed={'eta_pa': 60.0})
    assert times.arrived(last, [command]) == []
    assert times.close() == [(10 * PERIOD_NS, last)]


EVENTS = [
    (0, event_cdr('/kalman_node', WALL_NS, declared={'process_noise_pa_per_s2': 5.0e6})),
    (20 * PERIOD_NS, event_cdr('/arc_node', WALL_NS + 1, changed={'k_p_per_s': 80.0, 'eta_pa': 900.0})),
    (30 * PERIOD_NS, event_cdr('/kalman_node', WALL_NS + 2, changed={'process_noise_pa_per_s2': 3.0e7,
                                                                      'measurement_noise_pa': 700.0})),
    (40 * PERIOD_NS, event_cdr('/arc_node', WALL_NS + 3, changed={'k_p_per_s': 90.0})),
    (50 * PERIOD_NS, event_cdr('/trajectory_node', WALL_NS + 4, changed={'gains': [1.0, 2.0], 'on': True},
                               deleted=('old_name',))),
]
"""A session's events at their bag times: a declaration at start-up, then live changes and a deletion."""


def bag_with_events(path: Path, custom: dict[str, str] | None = None) -> Path:
    writer = session_writer(path, 100, custom=custom)
    for ns, data in EVENTS:
        writer.write('/parameter_events', ns, data)
    writer.close()
    return path


def test_recorded_events_read_back_as_plain_values_and_as_ros2_bag_record_keeps_them(tmp_path: Path) -> None:
    rec = reader.read(bag_with_events(tmp_path / 'bag'))
    assert [(u.time_s, u.node, u.name, u.kind, u.value) for u in rec.parameter_updates] == [
        (0.0, '/kalman_node', 'process_noise_pa_per_s2', 'declared', 5.0e6),
        (0.02, '/arc_node', 'k_p_per_s', 'changed', 80.0), (0.02, '/arc_node', 'eta_pa', 'changed', 900.0),
        (0.03, '/kalman_node', 'process_noise_pa_per_s2', 'changed', 3.0e7),
        (0.03, '/kalman_node', 'measurement_noise_pa', 'changed', 700.0),
        (0.04, '/arc_node', 'k_p_per_s', 'changed', 90.0),
        (0.05, '/trajectory_node', 'gains', 'changed', (1.0, 2.0)), (0.05, '/trajectory_node', 'on', 'changed', True),
        (0.05, '/trajectory_node', 'old_name', 'deleted', None)]
    assert len(rec.data['time_s']) == 100  # the events place no period of their own
    # the same events as the mcap library reads them, with the message definition the bag holds
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    with (tmp_path / 'bag' / 'bag.mcap').open('rb') as f:
        heard = [(m.log_time, d.node) for _, c, m, d in make_reader(f, decoder_factories=[DecoderFactory()])
                 .iter_decoded_messages(topics=['/parameter_events'])]
    assert heard == [(ns, event_origin(data)[1]) for ns, data in EVENTS]

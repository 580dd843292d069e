"""/parameter_events in the bag: placed at session time, read back as plain values, listed with the values
they replaced, marked on the figures, and applied or not by replay, each for a stated reason."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import matplotlib.figure
import numpy as np
import pytest
from bag_support import PERIOD_NS, session_writer

from pneumatic_arc.bag import reader
from pneumatic_arc.bag.event_time import EventTimes, event_origin
from pneumatic_arc.bag.writer import typestore
from pneumatic_arc.experiment import config as config_file
from pneumatic_arc.experiment.live_changes import live_changes, starting_values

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
    assert times.arrived(early, [command], sent_ns[4] + 1000) == []
    assert times.sent(estimates, 5 * PERIOD_NS, sent_ns[5]) == []  # another node's message places nothing
    assert times.sent(command, 5 * PERIOD_NS, sent_ns[5]) == [(5 * PERIOD_NS, early)]
    # heard late, after commands 6..9 were recorded: placed at once, at the first command published after it
    for k in range(6, 10):
        times.sent(command, k * PERIOD_NS, sent_ns[k])
    late = event_cdr('/arc_node', sent_ns[7] + 5, changed={'k_s1_pa_per_s': 1e5})
    assert times.arrived(late, [command], sent_ns[7] + 5) == [(8 * PERIOD_NS, late)]
    # a node without a timing topic (ros2 param on the recorder itself): the newest period recorded
    assert times.arrived(event_cdr('/recorder_node', WALL_NS, changed={'x': 1}), [], WALL_NS) == [
        (9 * PERIOD_NS, event_cdr('/recorder_node', WALL_NS, changed={'x': 1}))]
    # a node on sim time stamps the event with the /clock it last heard (here period 3): the time it was
    # published places it, at the first period the change acts on
    sim = event_cdr('/arc_node', 3 * PERIOD_NS, changed={'eta_pa': 50.0})
    assert times.arrived(sim, [command], sent_ns[8] + 7) == [(9 * PERIOD_NS, sim)]
    # the session ends before the node publishes again: one period after its last message
    last = event_cdr('/arc_node', sent_ns[9] + 1, changed={'eta_pa': 60.0})
    assert times.arrived(last, [command], sent_ns[9] + 1) == []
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


def test_a_live_change_replaced_what_the_bag_says_the_session_started_with(tmp_path: Path) -> None:
    """Old values come from the dataclass defaults, the bag's parameter files (a later file over an earlier
    one, a node's own section over /**), a declaration at start-up and earlier changes, in that order."""
    second_file = ('/**:\n  ros__parameters:\n    measurement_noise_pa: 600.0\n'
                   'arc_node:\n  ros__parameters:\n    eta_pa: 1234.0\n')
    custom = {'parameters_0': config_file.session_file('arc').read_text(), 'parameters_1': second_file}
    rec = reader.read(bag_with_events(tmp_path / 'bag', custom))
    cfg = config_file.load(config_file.session_file('arc'))
    changes = live_changes(rec.custom_data, rec.parameter_updates)
    assert [(c.time_s, c.node, c.name, c.old, c.new) for c in changes] == [
        (0.02, '/arc_node', 'k_p_per_s', cfg.arc.k_p_per_s, 80.0),
        (0.02, '/arc_node', 'eta_pa', 1234.0, 900.0),                  # the second file's own section
        (0.03, '/kalman_node', 'process_noise_pa_per_s2', 5.0e6, 3.0e7),  # its declaration at start-up
        (0.03, '/kalman_node', 'measurement_noise_pa', 600.0, 700.0),  # the second file's /**
        (0.04, '/arc_node', 'k_p_per_s', 80.0, 90.0),                  # the change before
        (0.05, '/trajectory_node', 'gains', None, (1.0, 2.0)),         # nothing in the bag says what it was
        (0.05, '/trajectory_node', 'on', None, True),
        (0.05, '/trajectory_node', 'old_name', None, None)]
    assert changes[0].describe() == f'0.020 s /arc_node k_p_per_s {cfg.arc.k_p_per_s!r} -> 80.0'
    assert changes[-1].describe() == '0.050 s /trajectory_node old_name ? -> (deleted)'
    # a bag without parameter files: the dataclass defaults
    from pneumatic_arc.control.arc import ArcParams
    assert starting_values({})['arc_node']['k_p_per_s'] == ArcParams().k_p_per_s


def test_replay_says_which_live_changes_it_did_not_apply_and_why(tmp_path: Path) -> None:
    """A change replay cannot apply leaves the replay as it was, and is named with its reason."""
    from graph_support import SHORT

    from pneumatic_arc.bag.parameter_events import ParameterUpdate
    from pneumatic_arc.bag.reader import Recording
    from pneumatic_arc.experiment import replay, runner, scenario

    path = tmp_path / 'short.yaml'
    path.write_text(SHORT)
    result = runner.run(scenario.load(path), 'arc')
    custom = {'controller': 'arc', 'scenario': SHORT, 'parameters_0': config_file.session_file('arc').read_text()}
    updates = [ParameterUpdate(0.5, '/plant_node', 'max_pressure_b_pa', 'changed', 5e5),
               ParameterUpdate(0.6, '/arc_node', 'use_sim_time', 'changed', True),
               ParameterUpdate(0.7, '/arc_node', 'k_p_per_s', 'changed', 80.0)]
    rec = Recording(tmp_path, dict(result.data), custom, partial=False, parameter_updates=updates)
    held = replay.replay(rec, {'k_p_per_s': result_gain(custom)})
    assert held.applied == []
    assert [why for _, why in held.not_applied] == ['the replay does not rerun plant_node',
                                                    'use_sim_time is not a parameter arc_node computes with',
                                                    '--set holds k_p_per_s for the whole replay']
    assert all(v == 0.0 for v in held.max_abs_difference.values()), held.max_abs_difference
    applied = replay.replay(rec)
    assert [c.name for c in applied.applied] == ['k_p_per_s']
    k = round(0.7 * 1000)
    moved = np.nonzero(applied.data['u_b_v'] != result.data['u_b_v'])[0]
    assert moved[0] == k  # from the change's period on, not before


def result_gain(custom: dict[str, str]) -> float:
    """The bag's own k_p_per_s (a --set that changes nothing)."""
    return config_file.from_sections(config_file.parse_sections(custom['parameters_0'], 'p'), 'p').arc.k_p_per_s


def test_figures_mark_each_change_on_every_time_axis(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from pneumatic_arc.evaluation import figures
    from pneumatic_arc.experiment import runner, scenario

    drawn: list[matplotlib.figure.Figure] = []
    monkeypatch.setattr(matplotlib.figure.Figure, 'savefig', lambda fig, *a, **k: drawn.append(fig))
    monkeypatch.setattr(figures.plt, 'close', lambda fig: None)
    from graph_support import SHORT
    path = tmp_path / 'short.yaml'
    path.write_text(SHORT)
    data = runner.run(scenario.load(path), 'arc').data
    run = figures.Series('ARC', 'short_step', 'arc', data, ((0.7, 'k_p_per_s = 80.0'),))
    figures.draw([run, dataclasses.replace(run, label='PID', controller='pid', changes=())], tmp_path / 'fig')
    assert len(drawn) == 6
    for fig in drawn:
        for ax in fig.axes:
            marks = [line for line in ax.get_lines() if np.array_equal(np.asarray(line.get_xdata()), [0.7, 0.7])]
            assert len(marks) == 1, fig.axes[0].get_title()
        assert [t.get_text() for t in fig.axes[0].texts if 'k_p_per_s' in t.get_text()] == ['ARC: k_p_per_s = 80.0']

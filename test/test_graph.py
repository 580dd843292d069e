"""The node graph: lockstep sessions equal the in-process runner; bags read by two readers; live parameters."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from graph_support import (
    ROOT,
    call_service,
    enter_domain,
    leave_domain,
    live_setter,
    needs_install,
    node_and_client,
    session_heard,
    short_file,
    start_cli,
    wait_for_progress,
)

from pneumatic_arc.bag import reader as bag_reader
from pneumatic_arc.experiment import config as config_file
from pneumatic_arc.experiment import domains, runner, scenario, session


@needs_install
@pytest.mark.parametrize(('controller', 'compose', 'changes'), [
    ('arc', False, {}), ('pid', True, {}),
    # the preview read 3 periods ahead; chamber B's filter the other way than the shipped file has it (None:
    # driven by the model, with the voltage the sample says applied, or not)
    ('arc', True, {'feedforward_lead_s': 0.003, 'flow_error_bound': 0.3, 'model_input': None}),
    ('arc', False, {'model_input': None, 'process_noise_pa_per_s2': 2.4e7})])  # PID's gains need their filter
def test_lockstep_session_equals_the_in_process_run(short_scenario: scenario.Scenario, tmp_path: Path, controller: str,
                                                    compose: bool, changes: dict[str, float | None]) -> None:
    cfg = config_file.load(config_file.session_file(controller))
    params_file = None
    if changes:
        kalman = {k: v for k, v in changes.items() if k in {f.name for f in dataclasses.fields(cfg.kalman)}}
        if 'model_input' in kalman:
            kalman['model_input'] = not cfg.kalman.model_input
        own = {k: v for k, v in changes.items() if k not in kalman}
        cfg = dataclasses.replace(cfg, kalman=dataclasses.replace(cfg.kalman, **kalman))  # type: ignore[arg-type]
        if own:
            cfg = dataclasses.replace(cfg, arc=dataclasses.replace(cfg.arc, **own))  # type: ignore[arg-type]
        params_file = tmp_path / f'{controller}.yaml'
        config_file.write(params_file, cfg, controller, 'test: shipped gains with a lead, or the filter flipped')
    result = session.run_session(short_scenario, controller, tmp_path / 'bag', compose=compose, quiet=True,
                                 params_file=params_file)
    recorded = bag_reader.read(result.bag)
    assert not recorded.partial
    reference = runner.run(short_scenario, controller, config=cfg)
    assert len(recorded.data['u_b_v']) == short_scenario.steps
    np.testing.assert_allclose(recorded.data['u_b_v'], reference.data['u_b_v'], rtol=0, atol=1e-9)
    np.testing.assert_allclose(recorded.data['u_a_v'], reference.data['u_a_v'], rtol=0, atol=1e-9)
    np.testing.assert_array_equal(recorded.data['p_b_measured_pa'], reference.data['p_b_measured_pa'])
    # the streams that travel ten periods to a message (nodes/batches.py) land on their own periods, every one
    state = ('q_md_kg_per_s', 'd_p0_hat_pa_per_s', 'cq_in_a1', 'cq_out_a2') if controller == 'arc' else ('pid_i_v',)
    for column in ('p_b_true_pa', 'temperature_b_k', *state):
        assert np.isfinite(recorded.data[column]).all(), column
        np.testing.assert_allclose(recorded.data[column], reference.data[column], rtol=1e-12, atol=0, err_msg=column)
    assert recorded.custom_data['controller'] == controller
    assert 'k_p_per_s' in recorded.custom_data['parameters_0'] or 'pid_node' in recorded.custom_data['parameters_0']


@needs_install
@pytest.mark.parametrize(('mode', 'compose'), [('lockstep', False),
                                              pytest.param('realtime', True, marks=pytest.mark.serial)])
def test_every_node_keeps_session_time_as_its_clock(tmp_path: Path, mode: str, compose: bool) -> None:
    """Every node of a session runs on /clock (use_sim_time), which the bridge publishes at clock_rate_hz
    (100 Hz of session time): /clock goes out at every tick in order, each node's /diagnostics is stamped
    in session time as the samples are (not wall time), and the bag says where session time sat on the
    wall clock."""
    import time

    from diagnostic_msgs.msg import DiagnosticArray
    from pneumatic_arc_msgs.msg import RigSample
    from rosgraph_msgs.msg import Clock

    from pneumatic_arc.nodes.qos import BEST_EFFORT_SENSOR_QOS, SENSOR_QOS

    path = short_file(tmp_path, 3.0, motion_end_s=2.5)
    sc = scenario.load(path)
    clock: list[int] = []
    samples: list[int] = []
    statuses: dict[str, list[int]] = {}

    def listen(node: Any) -> None:
        # lockstep: every tick is asserted, so the listener takes /clock reliably with a deep queue (a depth of
        # one loses a tick whenever this process is slow to spin); real time: best effort, as rclpy's own clock
        # subscription, which either publisher matches
        node.create_subscription(Clock, '/clock', lambda m: clock.append(m.clock.sec * 10**9 + m.clock.nanosec),
                                 SENSOR_QOS if mode == 'lockstep' else BEST_EFFORT_SENSOR_QOS)
        node.create_subscription(RigSample, 'rig/sample', lambda m: samples.append(
            m.header.stamp.sec * 10**9 + m.header.stamp.nanosec), BEST_EFFORT_SENSOR_QOS)
        node.create_subscription(DiagnosticArray, '/diagnostics', on_status, 100)

    def on_status(m: Any) -> None:
        for status in m.status:
            statuses.setdefault(status.name, []).append(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec)

    wall_before = time.time_ns()
    result = session_heard(
        lambda domain: session.run_session(sc, 'arc', tmp_path / 'bag', mode=mode, compose=compose, quiet=True,
                                           domain_id=domain, plant_overrides={'expected_subscribers': '3'}),
        'test_clock', listen)
    assert isinstance(result, session.SessionResult)
    period_ns = round(1e9 / sc.control_rate_hz)
    tick_ns = 10 * period_ns  # 1 kHz control, 100 Hz clock
    assert clock and all(ns % tick_ns == 0 for ns in clock)
    if mode == 'lockstep':  # every tick from the first one after the listeners matched (looked at every 50 ms)
        assert result.stats['clock_messages'] >= 0.8 * sc.steps // 10
        assert np.all(np.isin(np.diff(clock), (0, tick_ns)))  # a re-sent step's tick goes again
    else:  # in order; a tick whose period an overrun skipped is not sent
        assert np.all(np.diff(clock) >= 0)
    last_sample_ns = max(samples)
    chain = ('plant_node', 'kalman_node', 'trajectory_node', 'arc_node')
    for node in chain:
        stamps = statuses.get(node, [])
        assert stamps, (node, sorted(statuses))
        # session time, as the samples: 0 before the first /clock, never past the last sample's stamp
        assert all(0 <= ns <= last_sample_ns for ns in stamps), (node, stamps, last_sample_ns)
    assert max(max(statuses[n]) for n in chain) > 0  # the clocks moved with /clock during the session
    anchor = json.loads(bag_reader.read(result.bag).custom_data['wall_clock_at_sample_ns'])
    assert anchor['stamp_ns'] == 0
    assert wall_before < anchor['wall_ns'] < time.time_ns()


@needs_install
@pytest.mark.serial
def test_real_time_sends_the_commands_best_effort_and_still_records_them(short_scenario: scenario.Scenario,
                                                                         tmp_path: Path) -> None:
    """In real time the valve commands go best effort (command_qos), publishers and subscribers alike,
    as the ROS graph reports them; the states stay reliable and transient local; the bag still holds
    the commands. A node started by hand keeps reliable, transient-local commands (lockstep)."""
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

    seen: dict[str, set[tuple[str, str, str]]] = {}

    def look(node: Any) -> None:
        for topic in ('/valve_a/command', '/valve_b/command', '/arc/state'):
            for kind, infos in (('pub', node.get_publishers_info_by_topic(topic)),
                                ('sub', node.get_subscriptions_info_by_topic(topic))):
                seen.setdefault(topic, set()).update(
                    (kind, i.node_name, i.qos_profile.reliability.name) for i in infos
                    if i.node_name not in ('test_qos', '_NODE_NAME_UNKNOWN_'))  # one not yet named, seen again
                if topic == '/arc/state' and kind == 'pub':
                    seen.setdefault('state durability', set()).update(i.qos_profile.durability.name for i in infos)

    result = session_heard(
        lambda domain: session.run_session(short_scenario, 'arc', tmp_path / 'rt', mode='realtime', quiet=True,
                                           domain_id=domain, plant_overrides={'expected_subscribers': '3'}),
        'test_qos', lambda node: node.create_timer(0.2, lambda: look(node)))
    assert isinstance(result, session.SessionResult)
    best_effort = ReliabilityPolicy.BEST_EFFORT.name
    for topic, publisher in (('/valve_a/command', 'open_loop_node'), ('/valve_b/command', 'arc_node')):
        assert seen[topic] == {('pub', publisher, best_effort), ('sub', 'plant_node', best_effort),
                               ('sub', 'recorder_node', best_effort)}, seen[topic]
    assert {r for _kind, _node, r in seen['/arc/state']} == {ReliabilityPolicy.RELIABLE.name}
    assert seen['state durability'] == {DurabilityPolicy.TRANSIENT_LOCAL.name}
    # the recorder hears the best-effort commands: the bag holds one for (nearly) every period the rig had one
    # in time (a stall of the machine can leave periods with none, which no QoS brings back)
    recorded = int(np.sum(np.isfinite(bag_reader.read(result.bag).data['u_b_v'])))
    answered = short_scenario.steps - result.stats['missing_commands']
    assert recorded >= 0.95 * answered > 0, (recorded, answered)
    # the simulated rig's sample is due at its deadline, on the bridge's clock: deadline -> rig/sample out ->
    # the commands taken at the next deadline is one period and the bridge's wake-up (rig/bridge/timing.py)
    stages = result.stats['bridge_timing']
    period_ms = short_scenario.period_s * 1e3
    assert 0.0 < stages['receipt_to_publication']['p50_ms'] < period_ms
    lap_ms = stages['receipt_to_publication']['p50_ms'] + stages['publication_to_commands']['p50_ms']
    assert 0.9 * period_ms < lap_ms < 2.0 * period_ms, stages
    with node_and_client('open_loop_node', ['-p', f'scenario_file:={short_scenario.path}'], 'test_qos') as (_p, c):
        end = time.monotonic() + 20
        while not (infos := c.get_publishers_info_by_topic('/valve_a/command')) and time.monotonic() < end:
            time.sleep(0.1)
        [info] = infos
        assert info.qos_profile.reliability == ReliabilityPolicy.RELIABLE
        assert info.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL


@needs_install
def test_bag_reads_the_same_with_mcap_and_rosbags(short_scenario: scenario.Scenario, tmp_path: Path) -> None:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    result = session.run_session(short_scenario, 'arc', tmp_path / 'bag', compose=True, quiet=True)
    recorded = bag_reader.read(result.bag)
    files = list(result.bag.glob('*.mcap'))
    assert len(files) == 1
    voltages: dict[int, float] = {}
    topics: set[str] = set()
    with files[0].open('rb') as f:
        for _schema, channel, _message, decoded in make_reader(f, decoder_factories=[DecoderFactory()]) \
                .iter_decoded_messages():
            topics.add(channel.topic)
            if channel.topic == '/valve_b/command':
                k = round((decoded.header.stamp.sec * 1e9 + decoded.header.stamp.nanosec) / 1e6)
                voltages[k] = decoded.voltage_v
    assert {'/rig/sample', '/rig/truth', '/estimator/pressures', '/reference/preview', '/arc/state',
            '/valve_a/command'} <= topics
    second = np.array([voltages[k] for k in range(short_scenario.steps)])
    np.testing.assert_array_equal(second, recorded.data['u_b_v'])
    # the same bag offline: replayed with its own parameters it reproduces the recorded estimates
    from pneumatic_arc.experiment import replay
    same = replay.replay(recorded)
    assert all(v == 0.0 for v in same.max_abs_difference.values()), same.max_abs_difference
    import sys
    out = subprocess.run([sys.executable, '-m', 'pneumatic_arc.cli', 'evaluate', str(result.bag), '--json',
                          '--report', str(tmp_path / 'report' / 'report.md')], cwd=ROOT, capture_output=True, text=True,
                         check=True)
    assert '"partial": false' in out.stdout
    assert len(list((tmp_path / 'report' / 'figures').glob('*.png'))) == 6


@needs_install
def test_arc_node_takes_a_valid_gain_and_refuses_an_invalid_one(short_scenario: scenario.Scenario) -> None:
    import rclpy
    from builtin_interfaces.msg import Duration
    from pneumatic_arc_msgs.msg import PressureEstimates, ReferencePreview, ValveCommand
    from rcl_interfaces.msg import Parameter as ParameterMsg
    from rcl_interfaces.msg import ParameterType, ParameterValue, SetParametersResult
    from rcl_interfaces.srv import SetParameters

    from pneumatic_arc.control.arc import ArcController, ArcParams
    from pneumatic_arc.control.area_map import AreaMap
    from pneumatic_arc.control.chamber_model import ChamberModel
    from pneumatic_arc.nodes.messages import stamp
    from pneumatic_arc.nodes.qos import COMMAND_QOS, PREVIEW_QOS, SENSOR_QOS

    with node_and_client('arc_node', ['-p', f'scenario_file:={short_scenario.path}'], 'test_client') as (_, node):
        commands: dict[int, float] = {}
        def on_command(m: ValveCommand) -> None:
            commands[m.header.stamp.nanosec // 1_000_000] = m.voltage_v

        node.create_subscription(ValveCommand, 'valve_b/command', on_command, COMMAND_QOS)
        pubs = {t: node.create_publisher(m, t, PREVIEW_QOS if t == 'reference/preview' else SENSOR_QOS)
                for t, m in (('estimator/pressures', PressureEstimates), ('reference/preview', ReferencePreview))}
        client = node.create_client(SetParameters, '/arc_node/set_parameters')
        assert client.wait_for_service(timeout_sec=20.0)
        deadline = time.monotonic() + 20.0
        while any(p.get_subscription_count() == 0 for p in pubs.values()) and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)

        # the reference at 300 kPa for the first 100 periods, handed ahead as one preview
        preview = ReferencePreview(sample_period=Duration(sec=0, nanosec=1_000_000))
        preview.header.stamp = stamp(0)
        preview.pressure_pa, preview.rate_pa_per_s, preview.position_m = [3e5] * 100, [0.0] * 100, [0.1] * 100
        pubs['reference/preview'].publish(preview)

        def send(k: int) -> float:
            header_stamp = stamp(k * 1_000_000)
            estimates = PressureEstimates(position_m=0.1, velocity_m_per_s=0.0)  # the sample's, passed on
            estimates.chamber_b.pressure_pa, estimates.supply.pressure_pa = 3.02e5, 5.5e5
            estimates.header.stamp = header_stamp
            pubs['estimator/pressures'].publish(estimates)
            end = time.monotonic() + 10.0
            while k not in commands and time.monotonic() < end:
                rclpy.spin_once(node, timeout_sec=0.05)
            return commands[k]

        def set_kp(value: float) -> SetParametersResult:
            request = SetParameters.Request(parameters=[ParameterMsg(name='k_p_per_s', value=ParameterValue(
                type=ParameterType.PARAMETER_DOUBLE, double_value=value))])
            return call_service(node, client, request).results[0]

        first = send(0)
        refused = set_kp(-5.0)
        assert not refused.successful and 'k_p_per_s' in refused.reason
        accepted = set_kp(90.0)
        assert accepted.successful
        second = send(1)
        # the same two steps through the core: default gains, then k_p = 90 from the second step
        # (the node was started without a parameter file: the defaults)
        arc = ArcController(ArcParams(), ChamberModel.from_plant(short_scenario.plant),
                            AreaMap.load(config_file.DEFAULT_AREA_MAP), config_file.flow_model(),
                            short_scenario.period_s)
        expected_first = arc.step(3.02e5, 5.5e5, 0.1, 0.0, 3e5, 0.0).voltage_v
        arc.set_params(ArcParams(k_p_per_s=90.0))
        expected_second = arc.step(3.02e5, 5.5e5, 0.1, 0.0, 3e5, 0.0).voltage_v
        assert first == pytest.approx(expected_first, abs=1e-12)
        assert second == pytest.approx(expected_second, abs=1e-12)
        assert second != pytest.approx(first, abs=1e-6)


@needs_install
@pytest.mark.parametrize('compose', [False, True])
def test_parameters_set_during_a_session_are_in_the_bag_and_replay_applies_them_at_their_times(
        short_scenario: scenario.Scenario, tmp_path: Path, compose: bool, capsys: pytest.CaptureFixture[str]) -> None:
    """What ``ros2 param set`` does mid-session, through the nodes' parameter services from a node beside
    the session: a gain of the controller and the Kalman filter's process noise. Both are in the bag at the
    period their node first answered with them; evaluate lists them with the values they replaced;
    replay applies them there and gives the recorded commands again, to the tolerance the graph has
    against the in-process run, where without them it does not."""

    from pneumatic_arc.cli.main import main
    from pneumatic_arc.experiment import replay
    from pneumatic_arc.experiment.live_changes import live_changes

    requests = [(300, '/arc_node', 'k_p_per_s', 80.0), (650, '/kalman_node', 'process_noise_pa_per_s2', 3.0e7)]
    futures: list[Any] = []

    listen = live_setter(requests, 'valve_b/command', futures)

    result = session_heard(
        lambda domain: session.run_session(short_scenario, 'arc', tmp_path / 'bag', compose=compose, quiet=True,
                                           domain_id=domain, plant_overrides={'expected_subscribers': '3'}),
        'test_live_parameters', listen, more=lambda: not all(f.done() for f in futures), linger_s=5.0)
    assert isinstance(result, session.SessionResult)
    assert len(futures) == 2 and all(f.done() and f.result().results[0].successful for f in futures)
    rec = bag_reader.read(result.bag)
    changes = live_changes(rec.custom_data, rec.parameter_updates)
    cfg = config_file.load(config_file.session_file('arc'))
    assert [(c.node, c.name, c.old, c.new) for c in changes] == [
        ('/arc_node', 'k_p_per_s', cfg.arc.k_p_per_s, 80.0),
        ('/kalman_node', 'process_noise_pa_per_s2', cfg.kalman.process_noise_pa_per_s2, 3.0e7)]
    assert 0.3 <= changes[0].time_s < changes[1].time_s < short_scenario.duration_s
    replayed = replay.replay(rec)
    assert replayed.applied == changes and replayed.not_applied == []
    assert replayed.max_abs_difference['u_b_v'] <= 1e-9, replayed.max_abs_difference
    for column in ('p_b_estimate_pa', 'dp_b_estimate_pa_per_s', 'd_p0_hat_pa_per_s'):
        assert replayed.max_abs_difference[column] <= 1e-12 * np.nanmax(np.abs(rec.data[column])), column
    unchanged = replay.replay(dataclasses.replace(rec, parameter_updates=[]))
    assert unchanged.max_abs_difference['u_b_v'] > 1e-3
    # one period early or late is not the same replay: the times are the periods, not near them
    k = round(changes[0].time_s / short_scenario.period_s)
    recorded, shifted = rec.data['u_b_v'], unchanged.data['u_b_v']
    assert recorded[k - 1] == pytest.approx(shifted[k - 1], abs=1e-9) and abs(recorded[k] - shifted[k]) > 1e-6
    assert main(['evaluate', str(result.bag)]) == 0
    listed = [line for line in capsys.readouterr().out.splitlines() if 'parameter changed' in line]
    assert listed == [f'{result.bag}: parameter changed at {c.describe()}' for c in changes]
    assert f'{cfg.arc.k_p_per_s!r} -> 80.0' in listed[0]


@needs_install
@pytest.mark.slow
def test_ctrl_c_stops_every_node_and_keeps_a_readable_bag(tmp_path: Path) -> None:
    import signal

    path = short_file(tmp_path, 30.0, 20.0)
    bag = tmp_path / 'bag'
    cli = start_cli(['experiment', str(path), '--controller', 'arc', '--bag', str(bag), '--quiet'])
    wait_for_progress(bag, rows=500)
    cli.send_signal(signal.SIGINT)
    out, err = cli.communicate(timeout=60)
    assert cli.returncode == 130, err
    assert 'Traceback' not in err
    assert 'partial' in out
    recorded = bag_reader.read(bag)
    assert recorded.partial and 100 < len(recorded.data['u_b_v']) < 30000
    leftover = subprocess.run(['pgrep', '-f', f'scenario_file:={path}'], capture_output=True, text=True)
    assert leftover.stdout.strip() == '', 'a node outlived the session'


@needs_install
@pytest.mark.slow
def test_a_node_that_dies_ends_the_session_naming_it(tmp_path: Path) -> None:
    path = short_file(tmp_path, 30.0, 20.0)
    bag = tmp_path / 'bag'
    cli = start_cli(['experiment', str(path), '--controller', 'arc', '--bag', str(bag), '--quiet'])
    wait_for_progress(bag)
    subprocess.run(['pkill', '-KILL', '-f', f'kalman_node --ros-args -p scenario_file:={path}'], check=True)
    _out, err = cli.communicate(timeout=60)
    assert cli.returncode == 2
    assert 'kalman_node' in err and str(bag) in err and 'Traceback' not in err
    assert bag_reader.read(bag).data['u_b_v'].size > 0
    leftover = subprocess.run(['pgrep', '-f', f'scenario_file:={path}'], capture_output=True, text=True)
    assert leftover.stdout.strip() == '', 'a node outlived the session'


def test_evaluate_refuses_what_is_not_a_session_bag(tmp_path: Path) -> None:
    import sys
    (tmp_path / 'notabag').mkdir()
    (tmp_path / 'notabag' / 'metadata.yaml').write_text('hello: world\n')
    for target in (tmp_path / 'missing', tmp_path / 'notabag'):
        out = subprocess.run([sys.executable, '-m', 'pneumatic_arc.cli', 'evaluate', str(target)], cwd=ROOT,
                             capture_output=True, text=True)
        assert out.returncode == 2, out.stderr
        assert 'Traceback' not in out.stderr and str(target) in out.stderr


@needs_install
def test_columnar_bag_decoding_equals_message_by_message(short_scenario: scenario.Scenario, tmp_path: Path) -> None:
    result = session.run_session(short_scenario, 'pid', tmp_path / 'bag', compose=True, quiet=True)
    fast, slow = bag_reader.read(result.bag), bag_reader.read(result.bag, fast=False)
    assert fast.data.keys() == slow.data.keys()
    for name in fast.data:
        np.testing.assert_array_equal(fast.data[name], slow.data[name])
    # the same bag damaged three ways: each an error naming the bag, exit 2, no traceback
    import shutil
    import sys
    bad = {}
    for kind in ('zeroed', 'truncated'):
        copy = tmp_path / kind
        shutil.copytree(result.bag, copy)
        mcap = next(copy.glob('*.mcap'))
        data = bytearray(mcap.read_bytes())
        if kind == 'zeroed':
            data[len(data) // 3:len(data) // 3 + 5000] = bytes(5000)
        else:
            data = data[:len(data) // 2]
        mcap.write_bytes(bytes(data))
        bad[kind] = copy
    # damage that still parses: one valve command's stamp overwritten inside its (unchecked) chunk
    from rosbags.highlevel import AnyReader
    with AnyReader([result.bag]) as r:
        conn = next(c for c in r.connections if c.topic == '/valve_b/command')
        raw = bytes(next(m for i, m in enumerate(r.messages(connections=[conn])) if i == 100)[2])
    copy = tmp_path / 'stamp'
    shutil.copytree(result.bag, copy)
    mcap = next(copy.glob('*.mcap'))
    data = bytearray(mcap.read_bytes())
    at = data.find(raw)
    assert at > 0 and data.find(raw, at + 1) < 0  # uncompressed chunks: the message's bytes, once
    data[at + 4:at + 12] = (7).to_bytes(4, 'little') + bytes(4)  # after the 4-byte CDR header: sec, nanosec
    mcap.write_bytes(bytes(data))
    out = subprocess.run([sys.executable, '-m', 'pneumatic_arc.cli', 'evaluate', str(copy)], cwd=ROOT,
                         capture_output=True, text=True)
    assert out.returncode == 0 and 'the bag is damaged: 1 unreadable message(s)' in out.stdout, out.stdout
    assert np.isnan(bag_reader.read(copy).data['u_b_v'][100])  # left out, not put at 7 s
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore
    other = tmp_path / 'other'
    with Writer(other, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        store = get_typestore(Stores.ROS2_JAZZY)
        conn = writer.add_connection('/chatter', 'std_msgs/msg/String', typestore=store)
        writer.write(conn, 1, store.serialize_cdr(store.types['std_msgs/msg/String'](data='hi'), 'std_msgs/msg/String'))
    bad['other topics'] = other
    for kind, path in bad.items():
        out = subprocess.run([sys.executable, '-m', 'pneumatic_arc.cli', 'evaluate', str(path)], cwd=ROOT,
                             capture_output=True, text=True)
        assert 'Traceback' not in out.stderr, kind
        if out.returncode == 0:  # damage inside a chunk that still parses: said, not hidden
            assert kind == 'zeroed', (kind, out.stdout)
            if 'the bag is damaged' not in out.stdout:  # or it hit only what evaluate does not read
                same = bag_reader.read(path).data
                assert all(np.array_equal(same[k], fast.data[k], equal_nan=True) for k in fast.data), out.stdout
            continue
        assert out.returncode == 2 and str(path) in out.stderr, (kind, out.stderr)
    assert 'missing topics' in subprocess.run([sys.executable, '-m', 'pneumatic_arc.cli', 'evaluate', str(other)],
                                              cwd=ROOT, capture_output=True, text=True).stderr


class _Chaos:
    """Re-publishes what the plant sends: every message twice, and the one before it once more."""

    def __init__(self, node: object) -> None:
        from pneumatic_arc_msgs.msg import PressureEstimates, RigSample

        from pneumatic_arc.nodes.qos import SENSOR_QOS

        self.sent = 0
        self.previous: dict[str, object] = {}
        self.pubs = {}
        for topic, msg_type in (('rig/sample', RigSample), ('estimator/pressures', PressureEstimates)):
            self.pubs[topic] = node.create_publisher(msg_type, topic, SENSOR_QOS)  # type: ignore[attr-defined]
            node.create_subscription(msg_type, topic, self._relay(topic), SENSOR_QOS)  # type: ignore[attr-defined]

    def _relay(self, topic: str) -> Callable[[object], None]:
        def relay(msg: object) -> None:
            old = self.previous.get(topic)
            if old is not None and old is not msg:
                self.pubs[topic].publish(old)  # out of order: an older stamp after a newer one
            self.pubs[topic].publish(msg)  # duplicate
            self.previous[topic] = msg
            self.sent += 2
        return relay


@needs_install
def test_lockstep_shrugs_off_duplicated_and_out_of_order_messages(short_scenario: scenario.Scenario,
                                                                   tmp_path: Path) -> None:
    import threading

    import rclpy

    domain = domains.scratch()
    outcome: dict[str, object] = {}

    def run() -> None:
        try:
            outcome['result'] = session.run_session(short_scenario, 'pid', tmp_path / 'bag', domain_id=domain,
                                                    quiet=True)
        except session.SessionError as exc:
            outcome['error'] = exc

    env = session.session_environment(domain)
    node, saved = enter_domain(env, 'test_chaos')
    chaos = _Chaos(node)
    worker = threading.Thread(target=run)
    try:
        # the chaos node must be in the graph before step 0: the plant waits for 2 subscribers of
        # rig/sample, and this node is a third
        worker.start()
        while worker.is_alive():
            rclpy.spin_once(node, timeout_sec=0.01)
    finally:
        leave_domain(node, saved)
    worker.join()
    assert 'error' not in outcome, outcome
    assert chaos.sent > 1000
    recorded = bag_reader.read(tmp_path / 'bag')
    reference = runner.run(short_scenario, 'pid')
    np.testing.assert_array_equal(recorded.data['u_b_v'], reference.data['u_b_v'])


@needs_install
def test_parameter_service_refuses_each_kind_of_bad_value(short_scenario: scenario.Scenario) -> None:
    from rcl_interfaces.msg import Parameter as ParameterMsg
    from rcl_interfaces.msg import ParameterType, ParameterValue
    from rcl_interfaces.srv import GetParameters, SetParameters

    from pneumatic_arc.control.pid import PidParams

    with node_and_client('pid_node', ['-p', f'scenario_file:={short_scenario.path}'], 'test_parameters') as (_, node):
        setter = node.create_client(SetParameters, '/pid_node/set_parameters')
        getter = node.create_client(GetParameters, '/pid_node/get_parameters')
        assert setter.wait_for_service(timeout_sec=20.0) and getter.wait_for_service(timeout_sec=5.0)

        def call(client: object, request: object) -> object:
            return call_service(node, client, request)

        def double(name: str, value: float) -> ParameterMsg:
            return ParameterMsg(name=name, value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE,
                                                                double_value=value))

        cases = {
            'wrong type': [ParameterMsg(name='p', value=ParameterValue(type=ParameterType.PARAMETER_STRING,
                                                                       string_value='fast'))],
            'NaN': [double('p', float('nan'))],
            'out of range': [double('u_clamp_max', 12.0)],
            'min above max': [double('i_clamp_min', 3.0), double('i_clamp_max', 1.0)],
            'unknown strategy': [ParameterMsg(name='antiwindup_strategy', value=ParameterValue(
                type=ParameterType.PARAMETER_STRING, string_value='hope'))],
            'read-only': [ParameterMsg(name='use_estimate', value=ParameterValue(
                type=ParameterType.PARAMETER_BOOL, bool_value=False))],
        }
        for label, params in cases.items():
            results = call(setter, SetParameters.Request(parameters=params)).results  # type: ignore[attr-defined]
            assert not all(r.successful for r in results), label
            assert any(r.reason for r in results), label
        current = call(getter, GetParameters.Request(names=['p', 'i_clamp_min', 'i_clamp_max', 'u_clamp_max']))
        p, i_min, i_max, u_max = [v.double_value for v in current.values]  # type: ignore[attr-defined]
        # each set is checked on its own: whatever was applied left a consistent set (min <= max, in range)
        assert p == PidParams().p and i_min <= i_max and u_max <= 10.0
        ok = call(setter, SetParameters.Request(parameters=[double('p', 0.2)])).results  # type: ignore[attr-defined]
        assert ok[0].successful


@needs_install
def test_a_number_like_git_revision_reaches_the_bag_as_text(short_scenario: scenario.Scenario, tmp_path: Path,
                                                            monkeypatch: pytest.MonkeyPatch) -> None:
    """A short hash such as 871e168 reads as a float in YAML; the session must pass it as a string."""
    monkeypatch.setattr(session, 'git_revision', lambda: '871e168')
    result = session.run_session(short_scenario, 'pid', tmp_path / 'bag', compose=True, quiet=True)
    assert bag_reader.read(result.bag).custom_data['git_revision'] == '871e168'

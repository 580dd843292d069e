"""Sessions through the bridge against a rig target (the ``rig_target`` fixture: the Python reference target,
and the C target where it is built): real sockets, a faulty relay between, the bridge's lifecycle, a target
that dies, restarts or goes silent."""

from __future__ import annotations

import contextlib
import socket
import threading
import time
from pathlib import Path

import pytest
import strict
from graph_support import SHORT as SESSION  # the graph tests' short step scenario
from graph_support import needs_install, wait_for_progress
from rig_targets import RigTarget
from test_rig_protocol import SHORT

from pneumatic_arc.experiment import scenario
from pneumatic_arc.rig.link import protocol as p

ROOT = Path(__file__).resolve().parents[1]


# --- sessions through the bridge against the target (real sockets, a faulty relay between) --------



def _session_scenario(tmp_path: Path, duration_s: float = 1.2) -> scenario.Scenario:
    path = tmp_path / 'session.yaml'
    path.write_text(SESSION.replace('duration: 1.2', f'duration: {duration_s}')
                    .replace('end_s: 1.1', f'end_s: {min(1.1, duration_s)}'))
    return scenario.load(path)


@needs_install
def test_lockstep_over_a_faulty_link_equals_the_in_process_run(tmp_path: Path, rig_target: RigTarget) -> None:
    import numpy as np

    from pneumatic_arc.bag import reader as bag_reader
    from pneumatic_arc.experiment import runner, session
    from pneumatic_arc.rig.link.relay import Faults, FaultyRelay

    sc = _session_scenario(tmp_path)
    faults = Faults(loss=0.03, corrupt=0.02, duplicate=0.03, reorder=0.03, delay=0.02)
    with rig_target.start(sc.path, mode='lockstep', stats=tmp_path / 'target.json') as (proc, address), \
            FaultyRelay(address, faults, seed=4) as relay:
        host, port = relay.address
        result = session.run_session(sc, 'arc', tmp_path / 'bag', compose=True, quiet=True,
                                     plant_overrides={'backend': 'udp', 'rig_address': f'udp://{host}:{port}'})
        assert proc.wait(timeout=10) == 0
    recorded = bag_reader.read(result.bag)
    reference = runner.run(sc, 'arc')
    # every fault of the link was met, and none reached the control loop
    print(f'lockstep through the faulty relay: {relay.counts}')
    assert min(relay.counts.values()) > 0
    if rig_target.reference:  # the same simulator as the in-process run (the C target simulates a rig of its own)
        np.testing.assert_array_equal(recorded.data['p_b_measured_pa'], reference.data['p_b_measured_pa'])
        np.testing.assert_allclose(recorded.data['u_b_v'], reference.data['u_b_v'], rtol=0, atol=1e-9)
    else:
        assert len(recorded.data['time_s']) == sc.steps and np.all(np.isfinite(recorded.data['p_b_measured_pa']))
    assert np.all(np.isnan(recorded.data['p_b_true_pa']))  # a rig records what it measures, nothing else
    import json
    target = strict.loads((tmp_path / 'target.json').read_text())
    assert target['periods'] == sc.steps and target['commands_applied'] == sc.steps
    assert target['bad_datagrams'] > 0 and result.stats['link']['bad_datagrams'] > 0
    if rig_target.reference:
        assert result.stats['rig']['identity'].startswith('pneumatic_arc rig-target')
    # the bag says which rig it came from and what the link did
    assert recorded.custom_data['composed'] == 'true'  # how the session ran: composed, lockstep, over udp
    rig = strict.loads(recorded.custom_data['rig'])
    assert rig['mode'] == 'lockstep'
    assert rig['backend'] == 'udp' and rig['target']['identity'] == target['identity']
    assert rig['statistics']['link']['bad_datagrams'] == result.stats['link']['bad_datagrams']
    # and the target's own account of the session, as its STATS datagram gave it
    theirs = rig['statistics']['link']['extra']['target']
    assert {k: theirs[k] for k in ('periods', 'commands_applied', 'missed_periods', 'bad_datagrams')} == {
        k: target[k] for k in ('periods', 'commands_applied', 'missed_periods', 'bad_datagrams')}
    # the evaluation of a rig bag: no true errors (None in strict JSON, n/a in the table), figures drawn
    from pneumatic_arc.evaluation import figures, report
    from pneumatic_arc.evaluation.metrics import summarize_scenario
    metrics = summarize_scenario(recorded.data, sc)
    assert metrics['true'] is None and 'NaN' not in json.dumps(metrics)
    assert '| n/a | n/a |' in report.comparison_table([(sc, 'arc', metrics)])
    drawn = figures.draw([figures.Series('ARC', sc.name, 'arc', recorded.data)], tmp_path)
    assert len(drawn) >= 4 and all(f.stat().st_size > 10_000 for f in drawn)


@needs_install
@pytest.mark.slow
@pytest.mark.serial
def test_bridge_killed_in_real_time_leaves_the_rig_safe_within_the_watchdog(tmp_path: Path,
                                                                             rig_target: RigTarget) -> None:
    import signal
    import subprocess

    from pneumatic_arc.experiment import session

    sc = _session_scenario(tmp_path, duration_s=6.0)
    with rig_target.start(sc.path, mode='realtime', stats=tmp_path / 'target.json') as (proc, address):
        env = session.session_environment()
        bridge = subprocess.Popen(
            [str(session.executable('composed_session')), '--ros-args', '-p', f'scenario_file:={sc.path}',
             '-p', 'mode:=realtime', '-p', 'backend:=udp', '-p', f'rig_address:=udp://{address[0]}:{address[1]}',
             '-p', 'sensor_qos:=best_effort', '-p', 'expected_subscribers:=2', '-p', f'bag_path:={tmp_path / "bag"}',
             '-p', 'controller:=arc', '--params-file', str(ROOT / 'config' / 'arc.yaml')],
            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            wait_for_progress(tmp_path / 'bag', rows=1200)  # over 1 s of control, however long the start-up
            assert bridge.poll() is None
            bridge.send_signal(signal.SIGKILL)
            bridge.wait(timeout=10)
        finally:
            if bridge.poll() is None:
                bridge.kill()
        assert proc.wait(timeout=20) == 0
    stats = strict.loads((tmp_path / 'target.json').read_text())
    kill = stats['watchdog_trip_at'][-1]  # the kill is the last trip: no valid command came after it
    print(f'bridge killed: the target went to the safe state {kill["reaction_ms"]:.1f} ms after the last valid '
          f'command (watchdog 50 ms) at period {kill["period"]}, {stats["safe_state_periods"]} safe periods to '
          f'the end; trips before the kill (the bridge stalling > 50 ms): {stats["watchdog_trip_at"][:-1]}')
    assert stats['end'] == 'finished' and stats['periods'] == sc.steps, stats
    assert kill['reaction_ms'] <= 50.0 + 2.0, stats
    # held to the end: every period from the trip on is a safe one (and those of earlier trips, if any)
    assert sc.steps - kill['period'] <= stats['safe_state_periods'] <= sc.steps - kill['period'] + 60 * (
        stats['watchdog_trips'] - 1) + 2, stats
    assert stats['commands_applied'] > 500 and kill['period'] > 1000, stats


@needs_install
@pytest.mark.slow
@pytest.mark.parametrize('what', ['killed', 'restarted'])
@pytest.mark.serial
def test_a_target_that_dies_or_restarts_ends_the_session_with_a_reason_and_the_bag(tmp_path: Path, what: str,
                                                                                   rig_target: RigTarget) -> None:
    import subprocess

    from pneumatic_arc.bag import reader as bag_reader
    from pneumatic_arc.experiment import session

    sc = _session_scenario(tmp_path, duration_s=30.0)
    errors: list[str] = []
    with rig_target.start(sc.path, mode='realtime', stats=tmp_path / 'target.json') as (proc, address):
        def run() -> None:
            try:
                session.run_session(sc, 'arc', tmp_path / 'bag', compose=True, quiet=True, mode='realtime',
                                    plant_overrides={'backend': 'udp', 'rig_address': f'udp://{address[0]}:{address[1]}',
                                                     'rig_silence_timeout_s': '1.0' if what == 'killed' else '8.0'})
            except session.SessionError as exc:
                errors.append(str(exc))

        thread = threading.Thread(target=run)
        thread.start()
        wait_for_progress(tmp_path / 'bag', rows=1500)
        proc.kill()
        proc.wait()
        again = None
        if what == 'restarted':
            again = subprocess.Popen(rig_target.command(sc.path, mode='realtime', listen=f'{address[0]}:{address[1]}'),
                                     stdout=subprocess.DEVNULL)
        thread.join(timeout=60)
        if again is not None:
            again.kill()
            again.wait()
    assert not thread.is_alive() and len(errors) == 1
    reason = 'has been silent for' if what == 'killed' else 'no longer knows this session'
    assert reason in errors[0] and 'the bag so far is kept' in errors[0]
    assert len(bag_reader.read(tmp_path / 'bag').data['time_s']) > 1000


@needs_install
@pytest.mark.slow
@pytest.mark.serial
def test_lifecycle_drives_the_bridge_configure_activate_deactivate_cleanup(tmp_path: Path,
                                                                          rig_target: RigTarget) -> None:
    import rclpy
    from graph_support import call_service, node_and_client
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState, GetState
    from pneumatic_arc_msgs.msg import RigSample, ValveCommand

    from pneumatic_arc.nodes.qos import BEST_EFFORT_SENSOR_QOS, COMMAND_QOS

    # a watchdog of 200 ms: this test's Python client answers the samples and may stall for tens of ms
    # the target runs 3 s (it outlives the transitions, which cleanup ends: 'stopped'), the bridge 20 s
    sc_path = tmp_path / 'short.yaml'
    sc_path.write_text(SHORT.replace('duration: 0.6', 'duration: 3.0'))
    with rig_target.start(sc_path, mode='realtime', stats=tmp_path / 'target.json',
                          extra=('--watchdog-ms', '200')) as (target, address):
        short = sc_path.read_text().replace('duration: 3.0', 'duration: 20.0').replace('end_s: 0.5', 'end_s: 19.0')
        sc_path.write_text(short)
        # the target read the 3 s scenario already: it runs 3000 periods; the bridge follows the target
        args = ['-p', f'scenario_file:={sc_path}', '-p', 'mode:=realtime', '-p', 'sensor_qos:=best_effort',
                '-p', 'backend:=udp', '-p', f'rig_address:=udp://{address[0]}:{address[1]}', '-p', 'autostart:=false',
                '-p', 'command_timeout_s:=0.2']
        with node_and_client('plant_node', args, 'test_lifecycle') as (proc, node):
            get = node.create_client(GetState, '/plant_node/get_state')
            change = node.create_client(ChangeState, '/plant_node/change_state')
            assert get.wait_for_service(timeout_sec=20) and change.wait_for_service(timeout_sec=20)

            def state() -> str:
                return str(call_service(node, get, GetState.Request()).current_state.label)

            def transition(t: int) -> bool:
                return bool(call_service(node, change, ChangeState.Request(transition=Transition(id=t))).success)

            assert state() == 'unconfigured'
            assert transition(Transition.TRANSITION_CONFIGURE) and state() == 'inactive'
            pub_a = node.create_publisher(ValveCommand, 'valve_a/command', COMMAND_QOS)
            pub_b = node.create_publisher(ValveCommand, 'valve_b/command', COMMAND_QOS)
            seen: list[tuple[int, int]] = []

            def on_sample(msg: RigSample) -> None:
                k = msg.header.stamp.sec * 1000 + msg.header.stamp.nanosec // 1_000_000
                seen.append((k, msg.status))
                for pub, volts in ((pub_a, 0.0), (pub_b, 5.6)):
                    pub.publish(ValveCommand(header=msg.header, voltage_v=volts))

            node.create_subscription(RigSample, 'rig/sample', on_sample, BEST_EFFORT_SENSOR_QOS)
            assert transition(Transition.TRANSITION_ACTIVATE) and state() == 'active'
            end = time.monotonic() + 30
            while len(seen) < 200 and time.monotonic() < end:
                rclpy.spin_once(node, timeout_sec=0.01)
            assert transition(Transition.TRANSITION_DEACTIVATE) and state() == 'inactive'
            deactivated_at = seen[-1][0]
            while len(seen) < 400 and time.monotonic() < end:
                rclpy.spin_once(node, timeout_sec=0.01)
            assert transition(Transition.TRANSITION_CLEANUP) and state() == 'unconfigured'
            proc.terminate()
            proc.wait(timeout=10)
        assert target.wait(timeout=10) == 0
    stats = strict.loads((tmp_path / 'target.json').read_text())
    # the target heard the bridge all along (no watchdog trip): commands while active, the safe state
    # from the bridge after deactivate, and the end at cleanup
    assert stats['end'] == 'stopped' and stats['watchdog_trips'] == 0
    assert stats['commands_applied'] >= 190
    assert stats['safe_state_periods'] >= 150
    after = [status for k, status in seen if k > deactivated_at + 2]
    assert after and all(status & p.STATUS_SAFE_STATE for status in after)


@needs_install
@pytest.mark.slow
@pytest.mark.serial
def test_real_time_over_a_faulty_link_drops_what_is_bad_and_never_trips_the_watchdog(tmp_path: Path,
                                                                                      rig_target: RigTarget) -> None:

    from pneumatic_arc.bag import reader as bag_reader
    from pneumatic_arc.experiment import session
    from pneumatic_arc.rig.link.relay import Faults, FaultyRelay

    sc = _session_scenario(tmp_path, duration_s=5.0)
    faults = Faults(loss=0.02, corrupt=0.01, duplicate=0.02, reorder=0.02, delay=0.01, delay_s=0.003)
    # a 200 ms watchdog: these faults leave gaps of a few ms, so any trip would be theirs; at 50 ms a
    # Python bridge stalled by this shared 2-core machine (a relay in Python beside it) trips it alone
    with rig_target.start(sc.path, mode='realtime', stats=tmp_path / 'target.json',
                          extra=('--watchdog-ms', '200')) as (proc, address), \
            FaultyRelay(address, faults, seed=11) as relay:
        host, port = relay.address
        result = session.run_session(sc, 'arc', tmp_path / 'bag', mode='realtime', compose=True, quiet=True,
                                     plant_overrides={'backend': 'udp', 'rig_address': f'udp://{host}:{port}',
                                                      'command_timeout_s': '0.2'})
        assert proc.wait(timeout=10) == 0
    target = strict.loads((tmp_path / 'target.json').read_text())
    link = result.stats['link']
    to_target, to_bridge = relay.directions
    print(f'real time through the faulty relay (to target {to_target}, to bridge {to_bridge}): target missed '
          f'{target["missed_periods"]} of {target["periods"]}, watchdog trips {target["watchdog_trips"]}; bridge '
          f'lost {link["lost_samples"]}, stale {link["stale_samples"]}, bad {link["bad_datagrams"]}')
    assert target['end'] == 'finished' and target['periods'] == sc.steps
    # a flipped bit never passes the CRC-32: every corrupted datagram is counted bad, on the side it reached (at the
    # target, a corrupted HELLO before the session is in no session's count, N6)
    outside = target['bad_datagrams_outside_session'] if rig_target.reference else 0
    if rig_target.reference:
        assert target['bad_datagrams'] + outside == to_target['corrupted']
    else:  # another target's count of bad datagrams outside a session is its own (N6): not in the file
        assert target['bad_datagrams'] <= to_target['corrupted']
    assert link['bad_datagrams'] == to_bridge['corrupted']
    # isolated losses never leave the rig without a valid command for its 50 ms watchdog
    assert target['watchdog_trips'] == 0 and target['safe_state_periods'] == 0
    # a sample lost, corrupted or held back behind the next one leaves a gap; one that comes again or late is dropped
    assert link['lost_samples'] >= to_bridge['lost'] + to_bridge['corrupted']
    assert link['stale_samples'] >= to_bridge['duplicated'] - to_bridge['corrupted']
    # a duplicated command is applied once
    assert target['stale_commands'] >= to_target['duplicated'] - to_target['corrupted']
    assert target['commands_applied'] <= sc.steps
    recorded = bag_reader.read(result.bag)
    # the bag ends at the last sample that reached the bridge: the link may lose the last one or two too (a
    # fresh clone's run lost sample 4999 of 5000)
    assert sc.steps - 3 <= len(recorded.data['time_s']) <= sc.steps
    # the bridge's own stages lie inside the rig's loop (its sample sent -> the answer back)
    stages = result.stats['bridge_timing']
    assert set(stages) == {'arrival_to_receipt', 'receipt_to_publication', 'publication_to_commands',
                           'commands_to_sent'}  # the first from the kernel's receive timestamps (Linux)
    assert 0.0 < sum(s['p50_ms'] for s in stages.values()) <= target['latency_p99_ms']


@needs_install
@pytest.mark.serial
def test_a_silent_target_puts_an_error_on_diagnostics_and_the_bridge_stops_with_the_reason(tmp_path: Path) -> None:
    """B6, B9, B4: a target that goes silent mid-session: ERROR on /diagnostics, exit 1, the reason in the
    statistics; and what the bridge sent the target is what a conforming target acts on: one COMMAND per
    sample in rising order (no command answering a sample already answered, which a target drops as
    stale), then BYE; the sentence names the target's watchdog as what keeps the valves safe."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from graph_support import node_and_client
    from pneumatic_arc_msgs.msg import RigSample, ValveCommand

    from pneumatic_arc.nodes.qos import BEST_EFFORT_SENSOR_QOS, COMMAND_QOS

    path = tmp_path / 'short.yaml'
    path.write_text(SHORT)
    fake = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    fake.bind(('127.0.0.1', 0))
    fake.settimeout(20.0)
    heard: list[p.Datagram] = []

    def target_that_goes_silent() -> None:
        data, addr = fake.recvfrom(2048)
        _, hello = p.decode(data)
        assert isinstance(hello, p.Hello)
        fake.sendto(p.encode(p.Welcome(hello.session, 1_000_000, hello.watchdog_ms, 600, 0.0, 10.0, 0.0, 'silent'),
                             0), addr)
        while not isinstance(p.decode(fake.recvfrom(2048)[0])[1], p.Start):
            pass
        fake.setblocking(False)
        for k in range(300):  # 0.3 s of samples, then nothing: the target's power is cut, its receiver still on
            fake.sendto(p.encode(p.Sample(hello.session, k, k * 1_000_000, 2e5, 3e5, 5.5e5, 0.0, 0.0, 0, -1, 5.0, 5.0),
                                 k + 1), addr)
            time.sleep(0.001)
            with contextlib.suppress(BlockingIOError):
                while True:
                    heard.append(p.decode(fake.recv(2048))[1])
        fake.settimeout(5.0)
        with contextlib.suppress(TimeoutError, OSError):
            while sum(isinstance(d, p.Bye) for d in heard) < 3:
                heard.append(p.decode(fake.recv(2048))[1])

    listener = threading.Thread(target=target_that_goes_silent, daemon=True)
    listener.start()
    stats = tmp_path / 'plant.json'
    host, port = fake.getsockname()
    args = ['-p', f'scenario_file:={path}', '-p', 'mode:=realtime', '-p', 'sensor_qos:=best_effort',
            '-p', 'backend:=udp', '-p', f'rig_address:=udp://{host}:{port}', '-p', 'rig_silence_timeout_s:=0.5',
            '-p', 'expected_subscribers:=0',
            '-p', f'stats_file:={stats}']
    with node_and_client('plant_node', args, 'test_silent') as (proc, node):
        pubs = [node.create_publisher(ValveCommand, f'valve_{v}/command', COMMAND_QOS) for v in 'ab']
        node.create_subscription(RigSample, 'rig/sample', lambda m: [
            pub.publish(ValveCommand(header=m.header, voltage_v=5.5)) for pub in pubs], BEST_EFFORT_SENSOR_QOS)
        errors: list[str] = []
        node.create_subscription(DiagnosticArray, '/diagnostics', lambda m: errors.extend(
            s.message for s in m.status if s.name == 'plant_node' and s.level == b'\x02'), 10)
        end = time.monotonic() + 30
        while proc.poll() is None and time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.02)
        for _ in range(20):
            rclpy.spin_once(node, timeout_sec=0.02)
        assert proc.poll() == 1
    listener.join(timeout=10)
    fake.close()
    assert any('has been silent for' in e for e in errors), errors
    failure = strict.loads(stats.read_text())['failure']
    assert 'has been silent for 0.5 s' in failure and 'its watchdog holds both valves in the safe state' in failure
    answers = [d.answers for d in heard if isinstance(d, p.Command)]
    assert len(answers) > 100 and answers == sorted(set(answers))
    byes = heard[-3:]
    assert all(isinstance(d, p.Bye) and d.reason == p.ByeReason.STOPPED for d in byes), byes


@needs_install
@pytest.mark.slow
def test_a_lockstep_bridge_deactivated_holds_the_safe_state_for_a_period_and_counts_it(tmp_path: Path) -> None:
    """``ros2 lifecycle set /plant_node deactivate`` in lockstep: the waiting sample is answered with the safe
    state, the next sample shows it held (status and applied voltages), and the bridge's statistics count
    exactly the periods its samples report in the safe state (the stop at the end answers one more)."""
    import json

    import rclpy
    from graph_support import call_service, node_and_client, short_file
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState
    from pneumatic_arc_msgs.msg import RigSample, ValveCommand

    from pneumatic_arc.nodes.qos import COMMAND_QOS, SENSOR_QOS
    from pneumatic_arc.rig.bridge.params import BridgeParams

    stats_file = tmp_path / 'plant.json'
    args = ['-p', f'scenario_file:={short_file(tmp_path, 2.0)}', '-p', 'autostart:=false', '-p',
            'expected_subscribers:=1', '-p', 'wait_for_recorder:=false', '-p', f'stats_file:={stats_file}']
    with node_and_client('plant_node', args, 'test_deactivate') as (proc, node):
        change = node.create_client(ChangeState, '/plant_node/change_state')
        assert change.wait_for_service(timeout_sec=20)

        def transition(t: int) -> bool:
            return bool(call_service(node, change, ChangeState.Request(transition=Transition(id=t))).success)

        pubs = [node.create_publisher(ValveCommand, f'valve_{v}/command', COMMAND_QOS) for v in 'ab']
        seen: list[RigSample] = []

        def on_sample(msg: RigSample) -> None:
            seen.append(msg)
            for pub, volts in zip(pubs, (0.0, 5.6), strict=True):
                pub.publish(ValveCommand(header=msg.header, voltage_v=volts))

        node.create_subscription(RigSample, 'rig/sample', on_sample, SENSOR_QOS)
        assert transition(Transition.TRANSITION_CONFIGURE) and transition(Transition.TRANSITION_ACTIVATE)
        end = time.monotonic() + 60
        while len(seen) < 300 and time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.01)
        assert transition(Transition.TRANSITION_DEACTIVATE)
        settle = time.monotonic() + 1.0
        while time.monotonic() < settle:
            rclpy.spin_once(node, timeout_sec=0.01)
        proc.terminate()  # the stop answers the waiting sample with the safe state too: listen to the end
        while proc.poll() is None and time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.01)
    safe_v = BridgeParams().safe_voltage_v
    shown_safe = [m for m in seen if m.status & p.STATUS_SAFE_STATE]
    assert shown_safe, 'no sample after deactivate shows the safe state'
    last = seen[-1]
    assert last.status & p.STATUS_SAFE_STATE
    assert (last.valve_a_applied_v, last.valve_b_applied_v) == (pytest.approx(safe_v), pytest.approx(safe_v))
    stats = json.loads(stats_file.read_text())
    assert stats['safe_state_periods'] == len({m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
                                               for m in shown_safe}) >= 1


@needs_install
def test_a_target_that_runs_until_bye_puts_its_stats_in_the_session_and_the_bag(tmp_path: Path,
                                                                               rig_target: RigTarget) -> None:
    """R6, B3, B8, B10: a target whose WELCOME says 0 periods (``rig-target --until-bye``) runs until the bridge
    ends the session; the bridge publishes the scenario's steps only, ends the session with BYE once it has
    answered the last, and the target's STATS reach the session's JSON (``link``) and the bag."""
    from pneumatic_arc.bag import reader as bag_reader
    from pneumatic_arc.experiment import session

    sc = _session_scenario(tmp_path, duration_s=0.8)
    with rig_target.start(sc.path, mode='lockstep', stats=tmp_path / 'target.json', extra=('--until-bye',)) as (
            proc, address):
        result = session.run_session(sc, 'arc', tmp_path / 'bag', compose=True, quiet=True,
                                     plant_overrides={'backend': 'udp', 'rig_address': f'udp://{address[0]}:{address[1]}'})
        assert proc.wait(timeout=10) == 0
    target = strict.loads((tmp_path / 'target.json').read_text())
    assert result.stats['rig']['periods'] == 0 and target['end'] == 'stopped'
    theirs = result.stats['link']['extra']['target']
    assert {k: theirs[k] for k in ('periods', 'commands_applied', 'bad_datagrams')} == {
        k: target[k] for k in ('periods', 'commands_applied', 'bad_datagrams')}
    assert target['commands_applied'] == sc.steps
    recorded = bag_reader.read(result.bag)
    assert len(recorded.data['time_s']) == sc.steps
    assert strict.loads(recorded.custom_data['rig'])['statistics']['link']['extra']['target'] == theirs

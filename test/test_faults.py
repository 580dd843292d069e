"""Faults and load: what a rig sees when a node dies, goes silent or falls behind, asserted as effects."""

from __future__ import annotations

import re
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import strict
from graph_support import (
    enter_domain,
    kill_and_respawn,
    leave_domain,
    needs_install,
    node_and_client,
    session_heard,
    short_file,
)

from pneumatic_arc.bag import reader as bag_reader
from pneumatic_arc.experiment import config as config_file
from pneumatic_arc.experiment import domains, scenario, session
from pneumatic_arc.rig.bridge.params import BridgeParams

CHARGE_V = 6.0
"""The silent controller's last command: valve B charging chamber B (5 V is the closed centre)."""


@needs_install
@pytest.mark.serial
def test_a_silent_controller_that_was_charging_stops_the_charging_within_the_timeout(tmp_path: Path) -> None:
    """The controller answers 0.1 s with valve B at 6 V, then goes silent. The rig holds 6 V for
    command_timeout_s (50 ms), then both valves go to the closed centre: chamber B's true pressure
    stops rising within the timeout plus the spool's response (100 Hz, damping 0.7: about 10 ms)."""

    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from pneumatic_arc_msgs.msg import RigSample, RigTruth, ValveCommand

    from pneumatic_arc.nodes.qos import BEST_EFFORT_SENSOR_QOS, COMMAND_QOS

    path = short_file(tmp_path, 3.0)
    path.write_text(path.read_text().replace('travel_m: 0.1', 'travel_m: 0.0'))  # the piston held still
    sc = scenario.load(path)
    stats = tmp_path / 'stats.json'
    args = ['-p', f'scenario_file:={path}', '-p', 'mode:=realtime', '-p', 'sensor_qos:=best_effort',
            '-p', f'stats_file:={stats}', '-p', 'expected_subscribers:=1']
    with node_and_client('plant_node', args, 'test_controller') as (proc, node):
        pub_a = node.create_publisher(ValveCommand, 'valve_a/command', COMMAND_QOS)
        pub_b = node.create_publisher(ValveCommand, 'valve_b/command', COMMAND_QOS)
        answered = {'count': 0, 'stop': False, 'last_k': -1}
        safe_from: list[int] = []
        warnings: list[str] = []
        true_b: dict[int, float] = {}

        def on_sample(msg: RigSample) -> None:
            k = msg.header.stamp.sec * 1000 + msg.header.stamp.nanosec // 1_000_000
            if msg.status & RigSample.STATUS_SAFE_STATE and not safe_from and answered['stop']:
                safe_from.append(k)
            if answered['stop']:
                return
            for pub, volts in ((pub_a, 0.0), (pub_b, CHARGE_V)):
                pub.publish(ValveCommand(header=msg.header, voltage_v=volts))
            answered['count'] += 1
            answered['last_k'] = k

        def on_truth(msg: RigTruth) -> None:  # ten samples a message, point i one period after point i - 1
            first = msg.header.stamp.sec * 1000 + msg.header.stamp.nanosec // 1_000_000
            for i in range(msg.count):
                true_b[first + i * msg.period_ns // 1_000_000] = msg.pressure_b_pa[i]

        def on_diagnostics(msg: DiagnosticArray) -> None:
            warnings.extend(s.message for s in msg.status if s.name == 'plant_node' and s.level == b'\x01')

        node.create_subscription(RigSample, 'rig/sample', on_sample, BEST_EFFORT_SENSOR_QOS)
        node.create_subscription(RigTruth, 'rig/truth', on_truth, BEST_EFFORT_SENSOR_QOS)
        node.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics, 10)
        end = time.monotonic() + 60.0
        while answered['count'] < 100 and time.monotonic() < end:  # about 0.1 s of answers, still charging
            rclpy.spin_once(node, timeout_sec=0.01)
        answered['stop'] = True  # the controller goes silent
        while proc.poll() is None and time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.05)
        assert proc.poll() == 0
    result = strict.loads(stats.read_text())
    last = answered['last_k']
    timeout = 50  # command_timeout_s in periods
    # the samples carry the safe-state bit from command_timeout_s after the last command on (a few
    # periods more: the command's own latency and the sample that notices)
    assert safe_from and timeout - 2 <= safe_from[0] - last <= timeout + 8, (safe_from, last)
    # and every period from then to the end is a safe one
    remaining = sc.steps - safe_from[0]
    assert remaining - 5 <= result['safe_state_periods'] <= remaining + 5, (result['safe_state_periods'], remaining)
    assert any('safe state' in w for w in warnings), warnings
    # the effect, on chamber B's true pressure: it rises while 6 V is held ...
    k = np.array(sorted(true_b))
    p = np.array([true_b[i] for i in k])

    def at(i: int) -> float:
        return float(np.interp(i, k, p))
    held = last + timeout
    charging_pa_per_s = (at(held) - at(held - 30)) / 0.030
    assert charging_pa_per_s > 2e5, charging_pa_per_s  # a charging valve, not the closed centre
    # ... and within the timeout plus the spool's response it stops: over the next 200 ms it rises less
    # than 2 % of what the held command would have added in that time (the gas cooling may lower it)
    stopped = safe_from[0] + 15
    rise = at(stopped + 200) - at(stopped)
    print(f'silent controller: safe state {safe_from[0] - last} periods after the last command; chamber B '
          f'charged at {charging_pa_per_s / 1e3:.0f} kPa/s before, rose {rise:.0f} Pa in the 200 ms after '
          f'(held, it would have risen {0.2 * charging_pa_per_s / 1e3:.0f} kPa); {result["safe_state_periods"]} '
          f'safe periods, then a leakage creep of {(p[-1] - at(stopped)) / ((k[-1] - stopped) * sc.period_s):.0f} Pa/s')
    assert rise < 0.02 * 0.2 * charging_pa_per_s
    # to the end of the run it creeps up only by the closed centre's leakage: under 2 % of the charging rate
    creep_pa_per_s = (np.max(p[k >= stopped]) - at(stopped)) / ((k[-1] - stopped) * sc.period_s)
    assert creep_pa_per_s < 0.02 * charging_pa_per_s, creep_pa_per_s


@needs_install
@pytest.mark.slow
@pytest.mark.serial
def test_recorder_killed_at_a_random_moment_loses_at_most_a_second(tmp_path: Path) -> None:
    import random
    import threading

    import rclpy
    from pneumatic_arc_msgs.msg import ValveCommand

    from pneumatic_arc.bag.repair import repair
    from pneumatic_arc.nodes.qos import COMMAND_QOS

    path = short_file(tmp_path, 40.0, 30.0)
    sc = scenario.load(path)
    bag = tmp_path / 'bag'
    domain = domains.scratch()
    failure: dict[str, Exception] = {}

    def run() -> None:
        try:
            session.run_session(sc, 'arc', bag, domain_id=domain, quiet=True)
        except session.SessionError as exc:
            failure['error'] = exc

    worker = threading.Thread(target=run)
    worker.start()
    env = session.session_environment(domain)
    node, saved = enter_domain(env, 'test_observer')
    last = {'k': -1}

    def on_command(msg: ValveCommand) -> None:
        last['k'] = max(last['k'], (msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec) // 1_000_000)

    node.create_subscription(ValveCommand, 'valve_b/command', on_command, COMMAND_QOS)
    try:
        end = time.monotonic() + 60.0
        while last['k'] < 0 and time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.05)
        kill_after = random.Random(7).uniform(2.0, 6.0)  # seeded: the same "random" moment every run
        until = time.monotonic() + kill_after
        progress: list[tuple[float, int]] = []
        while time.monotonic() < until:
            rclpy.spin_once(node, timeout_sec=0.01)
            progress.append((time.monotonic(), last['k']))
        subprocess.run(['pkill', '-KILL', '-f', f'recorder_node --ros-args -p scenario_file:={path.resolve()}'],
                       check=True)
        killed_at = time.monotonic()
        seen_at_kill = last['k']
    finally:
        leave_domain(node, saved)
    worker.join(timeout=60)
    assert 'recorder_node' in str(failure.get('error')), failure
    result = repair(bag)
    assert result.repaired
    recovered = bag_reader.read(bag)
    assert recovered.custom_data['recovered'] == 'true' and recovered.custom_data['controller'] == 'arc'
    last_recovered = int(np.max(np.nonzero(np.isfinite(recovered.data['u_b_v']))[0]))
    lost_steps = seen_at_kill - last_recovered
    # the writer flushes at least every 0.5 s of wall time: at most that much of the session is lost,
    # at the rate lockstep ran just before the kill (steps per wall second, over its last second)
    t_kill, k_kill = progress[-1]
    t_before, k_before = next((t, k) for t, k in progress if t >= t_kill - 1.0)
    rate = (k_kill - k_before) / (t_kill - t_before)
    bound = 0.5 * rate
    # the observer stopped listening when it started pkill: the recorder may hold the steps the session ran
    # until pkill was done (a loaded machine takes tens of ms to start it), at that rate
    ahead = rate * (killed_at - t_kill)
    print(f'killed after {kill_after:.1f} s: {seen_at_kill} steps seen, {last_recovered} recovered, '
          f'lost {lost_steps} steps ({lost_steps} ms of session time); lockstep ran {rate:.0f} steps/s, so '
          f'0.5 s of flush interval is {bound:.0f} steps; pkill took {1e3 * (killed_at - t_kill):.0f} ms '
          f'({ahead:.0f} steps)')
    assert -(ahead + 20) <= lost_steps <= 1.2 * bound + 20
    assert recovered.missing_periods == 0


@needs_install
@pytest.mark.serial
def test_real_time_statistics_count_what_a_slow_controller_did(tmp_path: Path) -> None:
    """A controller that answers three samples in four, each 0.5 ms late: the bridge's statistics
    must count the fourth as missed, put the latency above the 0.5 ms it waited, and measure a loop
    that kept the wall clock."""

    import rclpy
    from pneumatic_arc_msgs.msg import RigSample, ValveCommand

    from pneumatic_arc.nodes.qos import BEST_EFFORT_SENSOR_QOS, COMMAND_QOS

    delay_s = 0.0005
    path = short_file(tmp_path, 3.0)
    sc = scenario.load(path)
    stats = tmp_path / 'stats.json'
    args = ['-p', f'scenario_file:={path}', '-p', 'mode:=realtime', '-p', 'sensor_qos:=best_effort',
            '-p', f'stats_file:={stats}', '-p', 'expected_subscribers:=1', '-p', 'command_timeout_s:=0.5']
    with node_and_client('plant_node', args, 'test_slow_controller') as (proc, node):
        pub_a = node.create_publisher(ValveCommand, 'valve_a/command', COMMAND_QOS)
        pub_b = node.create_publisher(ValveCommand, 'valve_b/command', COMMAND_QOS)
        seen: list[tuple[float, int]] = []
        answered: list[int] = []

        def on_sample(msg: RigSample) -> None:
            k = msg.header.stamp.sec * 1000 + msg.header.stamp.nanosec // 1_000_000
            seen.append((time.monotonic(), k))
            if k % 4 == 3 and answered:
                return  # the fourth goes unanswered (but the first sample is answered: the rig's clock starts)
            time.sleep(delay_s)
            for pub, volts in ((pub_a, 0.0), (pub_b, 5.0)):
                pub.publish(ValveCommand(header=msg.header, voltage_v=volts))
            answered.append(k)

        node.create_subscription(RigSample, 'rig/sample', on_sample, BEST_EFFORT_SENSOR_QOS)
        end = time.monotonic() + 60.0
        while proc.poll() is None and time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.05)
        assert proc.poll() == 0, f'plant_node: exit {proc.poll()}, {len(seen)} samples seen, {len(answered)} answered'
    result = strict.loads(stats.read_text())
    unanswered = sc.steps - len(set(answered))  # every fourth, and what this client itself missed
    missed = result['missing_commands']
    wall_s = seen[-1][0] - seen[0][0]
    print(f"slow controller: {missed} periods counted without a fresh command, {unanswered} unanswered "
          f"({unanswered / sc.steps:.1%}); latency p50 {result['latency_p50_ms']:.2f} ms, p99 "
          f"{result['latency_p99_ms']:.2f} ms; loop {result['real_time_factor']:.3f}x, wall "
          f"{result['wall_time_s']:.3f} s (this client saw {wall_s:.3f} s from first to last sample)")
    assert unanswered >= sc.steps // 4 - 2
    assert sum(result['missing_by_second'].values()) == missed  # where they fell, by second of the session
    assert max(int(second) for second in result['missing_by_second']) < sc.duration_s
    # a period is missed when no answer came before the next sample: at least the unanswered ones, and
    # a few more (an answer late by more than a period: this Python client's 0.5 ms sleep overshoots;
    # 59-252 of 3000 periods measured here over 16 runs); but a period the bridge's late tick skipped
    # had no sample to answer: an overrun, not a missed command (a run on a loaded machine: 1461
    # unanswered, 1456 missed)
    assert unanswered - result['overruns'] - 2 <= missed <= unanswered + 0.10 * sc.steps
    # the latency is measured from the sample's publication to the command: never below the 0.5 ms waited
    assert delay_s * 1e3 <= result['latency_p50_ms'] <= delay_s * 1e3 + 1.5
    # the loop keeps the wall clock: sim time over wall time within 2 %, and the bridge's wall time is
    # what this client measured between its first and last sample (one period between them)
    assert 0.98 <= result['real_time_factor'] <= 1.02
    assert abs(result['wall_time_s'] - wall_s) < 0.02


def _diagnostics_during(run: Callable[[int], object], name: str) -> tuple[object, list[tuple[int, str]]]:
    """``run(domain)`` in a thread while this process listens to /diagnostics on that domain; returns
    what ``run`` returned and every (level, message) of node ``name`` heard (a subscriber of
    rig/sample too, graph_support.session_heard: on a loaded machine discovery took long enough to
    miss the first 7 of 19 ERRORs). It listens on for a moment after the session: a short lockstep
    session ends before this node has taken every status it was sent (one callback a turn, among
    the samples), and without that it once heard 5 of 19 ERRORs."""
    from diagnostic_msgs.msg import DiagnosticArray

    heard: list[tuple[int, str]] = []
    result = session_heard(run, 'test_diagnostics', lambda node: node.create_subscription(
        DiagnosticArray, '/diagnostics', lambda m: heard.extend(
            (s.level[0], s.message) for s in m.status if s.name == name), 100))
    return result, heard


@needs_install
def test_over_pressure_margin_holds_chamber_b_below_the_limit(short_scenario: scenario.Scenario,
                                                               tmp_path: Path) -> None:
    """The same demand with the default 20 kPa margin: valve B may not charge within it, so the true
    pressure stays at the limit's edge and venting is seldom needed."""
    from pneumatic_arc_msgs.msg import RigSample

    limit = 300e3
    result = session.run_session(short_scenario, 'arc', tmp_path / 'bag', compose=True, quiet=True,
                                 plant_overrides={'max_pressure_b_pa': f'{limit}'})
    data = bag_reader.read(result.bag).data
    status = data['rig_status'].astype(int)
    held = int(np.sum(status & RigSample.STATUS_INTERLOCK > 0))
    peak = float(np.nanmax(data['p_b_true_pa']))
    print(f'over-pressure margin: {held} periods held at the closed centre, {result.stats["vent_episodes"]} '
          f'venting episodes, true pressure max {peak / 1e3:.1f} kPa (limit {limit / 1e3:.0f})')
    assert held > 300  # the reference sits above the limit from 0.2 s on: the interlock works for most of it
    assert peak < limit + 5e3


@needs_install
def test_a_limit_written_3e5_on_the_command_line_is_the_limit_the_bridge_holds(short_scenario: scenario.Scenario,
                                                                              tmp_path: Path) -> None:
    """``--bridge-param max_pressure_b_pa=3e5`` was refused ("must be a number in Pa abs, not '3e5'"): the
    value is read as YAML 1.2 reads it, and the bridge holds chamber B at that limit, below the 330 kPa
    the scenario asks for."""
    from pneumatic_arc_msgs.msg import RigSample

    bag = tmp_path / 'bag'
    done = subprocess.run([sys.executable, '-m', 'pneumatic_arc.cli', 'experiment', str(short_scenario.path),
                           '--controller', 'arc', '--compose', '--quiet', '--bag', str(bag),
                           '--bridge-param', 'max_pressure_b_pa=3e5'], cwd=Path(__file__).parents[1],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    data = bag_reader.read(bag).data
    held = int(np.sum(data['rig_status'].astype(int) & RigSample.STATUS_INTERLOCK > 0))
    assert short_scenario.reference_spec['final_pa'] > 320e3  # the demand lies above the limit
    assert held > 300 and float(np.nanmax(data['p_b_true_pa'])) < 300e3 + 5e3


@needs_install
def test_over_pressure_vents_chamber_b_each_time_and_says_error_at_once(short_scenario: scenario.Scenario,
                                                                         tmp_path: Path) -> None:
    """The reference asks 330 kPa, the rig's limit is 300 kPa and no margin is kept below it: ARC charges
    into the limit again and again, and each time the bridge vents chamber B until 20 kPa below."""
    from pneumatic_arc_msgs.msg import RigSample

    limit = 300e3
    result, heard = _diagnostics_during(lambda domain: session.run_session(
        short_scenario, 'arc', tmp_path / 'bag', compose=True, quiet=True, domain_id=domain,
        plant_overrides={'max_pressure_b_pa': f'{limit}', 'overpressure_margin_pa': '0.0',
                         'expected_subscribers': '3'}), 'plant_node')  # kalman, recorder, us
    assert isinstance(result, session.SessionResult)
    data = bag_reader.read(result.bag).data
    venting = (data['rig_status'].astype(int) & RigSample.STATUS_VENTING) > 0
    episodes = int(np.sum(np.diff(venting.astype(int)) == 1))
    p_true = data['p_b_true_pa']
    # while it vents, chamber B empties: the true pressure falls over every venting period once the spool
    # has moved (the first 5 periods of an episode: the command's period and the spool's response)
    onset = np.flatnonzero(np.diff(venting.astype(int)) == 1) + 1
    settled = venting.copy()
    for i in onset:
        settled[i:i + 5] = False
    falling = np.diff(p_true)[settled[:-1]]
    print(f'over-pressure: {episodes} venting episodes, {int(np.sum(venting))} venting periods; true pressure '
          f'max {np.nanmax(p_true) / 1e3:.1f} kPa (limit {limit / 1e3:.0f}); falling in '
          f'{np.mean(falling < 0):.0%} of venting periods; ERRORs heard {sum(lvl == 2 for lvl, _ in heard)}')
    assert result.stats['vent_episodes'] == episodes >= 3
    assert np.sum(venting) >= 50
    assert np.mean(falling < 0) > 0.95
    # what the tube and the spool still deliver after the limit is seen: less than the default margin
    # (20 kPa), which is what that margin is for
    assert np.nanmax(p_true) < limit + BridgeParams().overpressure_margin_pa
    # every episode reached /diagnostics as an ERROR, without waiting for the 1 s report
    errors = [m for lvl, m in heard if lvl == 2]
    assert errors and all('over-pressure: venting' in m for m in errors)
    assert len(errors) >= episodes


@needs_install
@pytest.mark.slow
def test_a_restarted_controller_resumes_without_a_pressure_spike(tmp_path: Path) -> None:
    path = short_file(tmp_path, 8.0, 7.0)
    sc = scenario.load(path)
    result = kill_and_respawn(tmp_path, path, 'arc', 'arc_node', 4.0)  # well into the session, whatever the load
    data = bag_reader.read(result.bag).data
    d_hat = data['d_p0_hat_pa_per_s']
    # the restart shows as the estimates starting again from their initial values: the C_q estimate
    # jumps back (its own steps are 1e-4 at most) and d_p0_hat collapses toward zero
    # (between recorded states: a SIGKILL after the valve command leaves that period's state unrecorded)
    cq_in, cq_out = data['cq_in_a0'], data['cq_out_a0']
    recorded = np.flatnonzero(np.isfinite(cq_in) & np.isfinite(cq_out))
    cq_change = np.abs(np.diff(cq_in[recorded])) + np.abs(np.diff(cq_out[recorded]))
    jump = int(np.argmax(cq_change))
    restart = int(recorded[jump + 1])
    assert cq_change[jump] > 10.0 * np.sort(cq_change)[-2]
    # and d_p0_hat there is the new controller's first adaptation steps from zero, T Gamma_1 sum(psi(e_p)),
    # Eq. (16) with the shipped file's error schedule, psi(e) = e (rho + (1 - rho) min(1, (e/e_s)^2)):
    # its first states may be unrecorded (the recorder matches the new process's publisher a little
    # later), so the sum starts somewhere in that gap
    arc = config_file.load(config_file.session_file('arc')).arc
    rho, scale = arc.gamma_d_small_error_ratio, arc.gamma_d_error_scale_pa
    e_p = data['p_b_estimate_pa'] - data['p_b_desired_pa']
    psi = e_p * (rho + (1.0 - rho) * np.minimum(1.0, (e_p / scale) ** 2))
    gap = restart - int(recorded[jump]) - 1
    from_zero = [sc.period_s * arc.gamma_d_per_s * float(np.sum(psi[restart - m:restart + 1]))
                 for m in range(gap + 1)]
    assert any(d_hat[restart] == pytest.approx(v, rel=1e-9) for v in from_zero), (d_hat[restart], from_zero)
    error = np.abs(data['p_b_true_pa'] - data['p_b_desired_pa'])
    assert restart > 200
    before = float(np.max(error[max(0, restart - 1000):restart]))
    after = float(np.max(error[restart:restart + 1000]))
    print(f'restart at step {restart}: true error max {before:.0f} Pa before, {after:.0f} Pa after')
    unrecorded = {k: int(np.sum(np.isnan(v[restart:restart + 1000]))) for k, v in data.items()
                  if k in ('p_b_true_pa', 'p_b_desired_pa') and np.any(np.isnan(v[restart:restart + 1000]))}
    assert not unrecorded, unrecorded
    # the rig got a command every period; the bag lacks two kinds of them. The killed process's last
    # ones (published, then it died before DDS had handed them to the recorder too): inside the states'
    # gap at the kill. And the new process's first ones, until the recorder has matched its command
    # publisher: discovery matches a process's endpoints one by one, so its state topic can be matched
    # first (none on a quiet machine; 104 periods once on a loaded one): one run from the restart, short
    assert result.stats['missing_commands'] == 0
    lost = np.flatnonzero(np.isnan(data['u_b_v'][:-1]))
    late = lost[lost >= restart]
    assert len(late) < 500 and np.array_equal(late, np.arange(restart, restart + len(late))), (late, restart)
    assert all(int(recorded[jump]) < k < restart for k in lost[lost < restart]), (lost, int(recorded[jump]), restart)
    print(f'commands the bag lacks: {len(lost) - len(late)} at the kill, {len(late)} after the restart')
    # no spike: the restarted controller tracks within a small factor of how it tracked before
    # (measured runs: 357-590 Pa after, 350-584 Pa before)
    assert after < 1.5e3 and after < 3.0 * before


@needs_install
@pytest.mark.slow
@pytest.mark.serial
def test_real_time_under_load_counts_misses_and_keeps_commands_in_range(tmp_path: Path) -> None:
    import sys

    path = short_file(tmp_path, 5.0, 4.5)
    sc = scenario.load(path)
    hog = subprocess.Popen([sys.executable, '-c', 'while True: pass'])  # keeps the second core busy
    try:
        result = session.run_session(sc, 'arc', tmp_path / 'bag', mode='realtime', compose=True, quiet=True)
    finally:
        hog.kill()
        hog.wait()
    stats = result.stats
    assert stats['steps'] == sc.steps and 'missing_commands' in stats
    data = bag_reader.read(result.bag).data
    u = data['u_b_v'][np.isfinite(data['u_b_v'])]
    assert len(u) > 0.5 * sc.steps and np.all((u >= 0.0) & (u <= 10.0))
    print(f'real time with a busy second core: {stats["missing_commands"]} of {stats["steps"]} periods without a '
          f'fresh command, latency p99 {stats.get("latency_p99_ms", float("nan")):.1f} ms')


@needs_install
@pytest.mark.slow
def test_lockstep_survives_lost_messages_without_deadlock(tmp_path: Path) -> None:
    """The Kalman node is killed and respawned: the plant's messages to it are lost meanwhile; the
    plant re-sends the unanswered step (counted) and the session runs to its end."""
    path = short_file(tmp_path, 6.0, 5.0)
    result = kill_and_respawn(tmp_path, path, 'pid', 'kalman_node', 2.0)
    recorded = bag_reader.read(result.bag)
    assert not recorded.partial and recorded.missing_periods == 0
    # the plant re-sends the unanswered step once every resend_timeout_s while the Kalman node is gone,
    # not every period: more than one re-send (a start of the node takes 1-3 s here, 12 s on a loaded CI
    # machine), and no more than the session's wall time allows at that spacing
    timeout_s = BridgeParams().resend_timeout_s
    resends, wall_s = result.stats['resends'], result.stats['wall_time_s']
    print(f'lost messages: {resends} re-sends in {wall_s:.1f} s, session complete')
    assert 2 <= resends <= wall_s / timeout_s


@needs_install
def test_kalman_node_rejects_wild_readings_counts_them_and_warns(tmp_path: Path) -> None:
    """Samples with NaN, 1e308 and -5 Pa among good ones: every estimate stays finite, exactly those
    samples are flagged in ``rejected``, and /diagnostics says WARN with the count."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from pneumatic_arc_msgs.msg import PressureEstimates, RigSample
    from std_msgs.msg import Header

    from pneumatic_arc.nodes.messages import stamp
    from pneumatic_arc.nodes.qos import SENSOR_QOS

    path = short_file(tmp_path, 3.0)
    wild = {50: float('nan'), 120: 1e308, 121: -5.0, 300: float('inf')}
    with node_and_client('kalman_node', ['-p', f'scenario_file:={path}'], 'test_sensor') as (_, node):
        pub = node.create_publisher(RigSample, 'rig/sample', SENSOR_QOS)
        estimates: dict[int, PressureEstimates] = {}
        warnings: list[str] = []
        node.create_subscription(PressureEstimates, 'estimator/pressures', lambda m: estimates.setdefault(
            m.header.stamp.sec * 1000 + m.header.stamp.nanosec // 1_000_000, m), SENSOR_QOS)
        node.create_subscription(DiagnosticArray, '/diagnostics', lambda m: warnings.extend(
            s.message for s in m.status if s.name == 'kalman_node' and s.level == b'\x01'), 10)
        end = time.monotonic() + 30.0
        # Warm up until an estimate comes back: both directions matched, so none of the 400 is
        # published to a reader that has not matched yet (volatile topics keep nothing for it).
        first = 0
        while not estimates and time.monotonic() < end:
            pub.publish(RigSample(header=Header(stamp=stamp(first * 1_000_000)), pressure_b_pa=3e5,
                                  supply_pressure_pa=6e5))
            first += 1
            rclpy.spin_once(node, timeout_sec=0.1)
        for k in range(400):
            pub.publish(RigSample(header=Header(stamp=stamp((first + k) * 1_000_000)),
                                  pressure_b_pa=wild.get(k, 3e5 + 50.0 * k), supply_pressure_pa=6e5))
            rclpy.spin_once(node, timeout_sec=0.0)
        # /diagnostics comes once a second, each report counting the readings rejected since the one
        # before: a report may land inside the 400 samples and split the four (3, then 1)
        def counted() -> int:
            return sum(int(n) for w in warnings for n in re.findall(r'(\d+) implausible pressure readings', w))

        while (sum(k >= first for k in estimates) < 400 or counted() < len(wild)) and time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.05)
    estimates = {k - first: m for k, m in estimates.items() if k >= first}
    assert len(estimates) == 400
    flagged = {k for k, m in estimates.items() if m.rejected & 1}
    assert flagged == set(wild)
    b = np.array([estimates[k].chamber_b.pressure_pa for k in range(400)])
    assert np.all(np.isfinite(b))
    assert abs(b[-1] - (3e5 + 50.0 * 399)) < 1e3  # tracking the ramp again after the last wild one
    assert counted() == len(wild), warnings


@needs_install
def test_a_model_driven_filter_warns_when_the_rig_reports_no_applied_voltage(tmp_path: Path) -> None:
    """With ``model_input`` the filter predicts with the valve B voltage each sample says was applied;
    samples without one (NaN: a target that cannot say) are predicted without the model, counted,
    and /diagnostics says WARN; samples with one are not counted."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from pneumatic_arc_msgs.msg import PressureEstimates, RigSample
    from std_msgs.msg import Header

    from pneumatic_arc.nodes.messages import stamp
    from pneumatic_arc.nodes.qos import SENSOR_QOS

    path = short_file(tmp_path, 3.0)
    args = ['-p', f'scenario_file:={path}', '-p', 'model_input:=true']
    with node_and_client('kalman_node', args, 'test_applied') as (_, node):
        pub = node.create_publisher(RigSample, 'rig/sample', SENSOR_QOS)
        got: list[PressureEstimates] = []
        diagnostics: list[tuple[int, str, dict[str, str]]] = []
        node.create_subscription(PressureEstimates, 'estimator/pressures', got.append, SENSOR_QOS)
        node.create_subscription(DiagnosticArray, '/diagnostics', lambda m: diagnostics.extend(
            (s.level[0], s.message, {v.key: v.value for v in s.values}) for s in m.status
            if s.name == 'kalman_node'), 10)
        end = time.monotonic() + 30.0
        k = 0

        def send(applied_v: float) -> None:
            nonlocal k
            pub.publish(RigSample(header=Header(stamp=stamp(k * 1_000_000)), pressure_b_pa=3e5, supply_pressure_pa=6e5,
                                  valve_a_applied_v=5.0, valve_b_applied_v=applied_v))
            k += 1
            rclpy.spin_once(node, timeout_sec=0.0)

        while not got and time.monotonic() < end:  # matched both ways, with voltages applied
            send(5.0)
            rclpy.spin_once(node, timeout_sec=0.1)
        while not diagnostics and time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.05)
        quiet = list(diagnostics)
        for _ in range(30):
            send(float('nan'))
        diagnostics.clear()
        # a report may land inside the burst: the count is cumulative, so wait for all 30
        while (not diagnostics or diagnostics[-1][2]['unmodelled_samples'] != '30') and time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.05)
    assert quiet and all(v['model_input'] == 'true' and v['unmodelled_samples'] == '0' for _, _, v in quiet)
    warned = [m for level, m, _ in diagnostics if level == 1]
    assert warned and all('without a valve voltage applied' in m for m in warned), diagnostics
    assert diagnostics[-1][2]['unmodelled_samples'] == '30'


@needs_install
@pytest.mark.slow
@pytest.mark.serial
def test_real_time_leaves_the_safe_state_once_a_stalled_controller_answers_again(tmp_path: Path) -> None:
    """The controller stops answering for 0.5 s (SIGSTOP, then SIGCONT): the bridge holds both
    valves in the safe state from its command timeout on, and takes the commands again once they
    come, late ones included (a safe-state answer must not close the sample to them)."""
    import threading

    from graph_support import wait_for_progress
    from pneumatic_arc_msgs.msg import RigSample

    path = short_file(tmp_path, 6.0, 5.5)
    sc = scenario.load(path)
    outcome: dict[str, object] = {}

    def run() -> None:
        outcome['result'] = session.run_session(sc, 'arc', tmp_path / 'bag', mode='realtime', quiet=True)

    worker = threading.Thread(target=run)
    worker.start()
    wait_for_progress(tmp_path / 'bag', rows=500)
    pattern = f'arc_node --ros-args -p scenario_file:={path.resolve()}'
    subprocess.run(['pkill', '-STOP', '-f', pattern], check=True)
    time.sleep(0.5)
    subprocess.run(['pkill', '-CONT', '-f', pattern], check=True)
    worker.join(timeout=120)
    result = outcome['result']
    assert isinstance(result, session.SessionResult)
    timeout_s = BridgeParams().command_timeout_s
    safe = result.stats['safe_state_periods']
    print(f'controller stalled 0.5 s: {safe} periods in the safe state (timeout {timeout_s * 1e3:.0f} ms)')
    # the stall less the timeout, give or take the signals' and the middleware's own delays; a bridge
    # that never took the commands again would sit in the safe state to the end (about 4000 periods)
    assert 0.5 - timeout_s - 0.15 <= safe * sc.period_s <= 0.5 + 0.5
    status = bag_reader.read(result.bag).data['rig_status'][-1000:]
    status = status[np.isfinite(status)]
    assert len(status) > 500 and np.mean((status.astype(int) & RigSample.STATUS_SAFE_STATE) > 0) < 0.05

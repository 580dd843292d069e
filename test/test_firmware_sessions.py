"""The C reference target (build/firmware/parc-target) in sessions with the project's bridge, as a user
runs them: ``pneumatic-arc experiment --rig udp://...`` in lockstep and real time, ``evaluate`` on the
bag, a faulty link between (the project's relay), and the bridge SIGKILLed in the middle of a session.
Also its command line's errors and the bare loop it is measured against."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
from firmware_support import BARE_LOOP, STATS_FIELDS, TARGET, build, target_process
from graph_support import needs_install, short_file, wait_for_progress

ROOT = Path(__file__).resolve().parents[1]
STEPS_PER_S = 1000   # graph_support.SHORT runs at 1 kHz


def _experiment(scenario: Path, address: tuple[str, int], bag: Path, *extra: str) -> dict[str, Any]:
    """One session through the CLI against the target at ``address``; its --json output."""
    done = subprocess.run([sys.executable, '-m', 'pneumatic_arc.cli', 'experiment', str(scenario), '--controller',
                           'arc', '--rig', f'udp://{address[0]}:{address[1]}', '--bag', str(bag), '--quiet', '--json',
                           *extra], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    result: dict[str, Any] = json.loads(done.stdout)
    return result


def _evaluate(bag: Path) -> str:
    done = subprocess.run([sys.executable, '-m', 'pneumatic_arc.cli', 'evaluate', str(bag)], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-3000:]
    assert 'parc-target' in done.stdout   # the bag names the target it ran
    return done.stdout


def _stats(path: Path) -> dict[str, Any]:
    stats: dict[str, Any] = json.loads(path.read_text())
    return stats


def _the_targets_stats_reached_the_bag(result: dict[str, Any], target: dict[str, Any]) -> None:
    """B10: the STATS datagram, as the bridge put it in the session's statistics, is the file's account."""
    theirs = result['timing']['link']['extra']['target']
    assert theirs == {k: target[k] for k in STATS_FIELDS}


@needs_install
@pytest.mark.parametrize('until_bye', [False, True], ids=['n_periods', 'until_bye'])
def test_lockstep_session_runs_to_its_end_and_evaluate_reads_the_bag(tmp_path: Path, until_bye: bool) -> None:
    """N periods: the target ends with BYE 0 after the answer to sample N - 1 (L4). N = 0: the bridge
    ends with BYE 1 after its last step (B8), and the target's last sample is the one after it (N1)."""
    scenario = short_file(tmp_path, 1.2)
    steps = int(1.2 * STEPS_PER_S)
    with target_process('--mode', 'lockstep', '--periods', '0' if until_bye else str(steps), '--stats',
                        str(tmp_path / 't.json')) as (proc, address):
        result = _experiment(scenario, address, tmp_path / 'bag')
        assert proc.wait(timeout=10) == 0
    target = _stats(tmp_path / 't.json')
    assert target['end'] == ('stopped' if until_bye else 'finished') and target['mode'] == 'lockstep'
    assert target['periods'] == target['commands_applied'] == steps
    # the bridge never sent it a datagram that fails F1-F9, in the session or out of it
    assert target['bad_datagrams'] == target['bad_datagrams_outside_session'] == 0
    assert target['watchdog_trips'] == target['safe_state_periods'] == 0
    _the_targets_stats_reached_the_bag(result, target)
    assert result['timing']['rig']['identity'].startswith('pneumatic_arc parc-target')
    assert result['timing']['missing_commands'] == 0 and not result['partial']
    _evaluate(tmp_path / 'bag')


@needs_install
@pytest.mark.slow
@pytest.mark.serial
def test_real_time_composed_session_runs_its_n_periods(tmp_path: Path) -> None:
    """WELCOME's N is the scenario's steps: an overrun that skips the bridge's last step cannot leave it
    waiting for a sample that never comes (with N = 0 it would wait with no bound)."""
    scenario = short_file(tmp_path, 3.0, motion_end_s=2.5)
    steps = int(3.0 * STEPS_PER_S)
    with target_process('--mode', 'realtime', '--periods', str(steps), '--stats', str(tmp_path / 't.json')) as (
            proc, address):
        result = _experiment(scenario, address, tmp_path / 'bag', '--mode', 'realtime', '--compose')
        assert proc.wait(timeout=10) == 0
    target = _stats(tmp_path / 't.json')
    print(f'real time against the C target: {target["missed_periods"]} of {target["periods"]} periods without a '
          f'fresh command, {target["watchdog_trips"]} watchdog trips, tick lateness p99 {target["lateness_p99_us"]} us')
    assert target['end'] == 'finished' and target['mode'] == 'realtime' and target['periods'] == steps
    assert target['ticks'] == target['periods'] - target['overruns']   # each tick's lateness is counted
    assert target['commands_applied'] >= 0.5 * target['periods']   # at the default scheduler on a shared machine
    _the_targets_stats_reached_the_bag(result, target)
    _evaluate(tmp_path / 'bag')


@needs_install
@pytest.mark.slow
@pytest.mark.serial
def test_the_bridge_sigkilled_leaves_the_valves_safe_within_the_watchdog_and_a_period(tmp_path: Path) -> None:
    from pneumatic_arc.experiment import session

    scenario = short_file(tmp_path, 6.0, motion_end_s=5.0)
    steps = int(6.0 * STEPS_PER_S)
    with target_process('--mode', 'realtime', '--periods', str(steps), '--stats', str(tmp_path / 't.json')) as (
            proc, address):
        bridge = subprocess.Popen(
            [str(session.executable('composed_session')), '--ros-args', '-p', f'scenario_file:={scenario}',
             '-p', 'mode:=realtime', '-p', 'backend:=udp', '-p', f'rig_address:=udp://{address[0]}:{address[1]}',
             '-p', 'sensor_qos:=best_effort', '-p', 'expected_subscribers:=2', '-p', f'bag_path:={tmp_path / "bag"}',
             '-p', 'controller:=arc', '--params-file', str(ROOT / 'config' / 'arc.yaml')],
            env=session.session_environment(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            wait_for_progress(tmp_path / 'bag', rows=1200)   # over 1 s of control, however long the start-up
            assert bridge.poll() is None
            killed_ns = time.monotonic_ns()   # CLOCK_MONOTONIC, the target's clock too
            bridge.send_signal(signal.SIGKILL)
            bridge.wait(timeout=10)
        finally:
            if bridge.poll() is None:
                bridge.kill()
        assert proc.wait(timeout=30) == 0   # it runs its N periods in the safe state, then BYE 0
    target = _stats(tmp_path / 't.json')
    kill = target['watchdog_trip_at'][-1]   # no valid command came after the kill: the last trip is its
    print(f'bridge SIGKILLed: the C target was in the safe state {kill["reaction_ms"]:.2f} ms after the last valid '
          f'command (watchdog 50 ms, period 1 ms), {(kill["at_monotonic_ns"] - killed_ns) / 1e6:.2f} ms after the '
          f'kill, at period {kill["period"]}; tick lateness max {target["lateness_max_us"]} us')
    assert target['end'] == 'finished' and target['periods'] == steps
    # W4: within W + P of the last valid command, plus that tick's own lateness
    assert 50.0 <= kill['reaction_ms'] <= 50.0 + 1.0 + target['lateness_max_us'] / 1000.0
    assert kill['at_monotonic_ns'] - killed_ns <= (50 + 1) * 1_000_000 + target['lateness_max_us'] * 1000
    # and held to the end: every period from the trip on (and those of earlier trips, if any) is a safe one
    assert steps - kill['period'] <= target['safe_state_periods']
    assert kill['period'] > 1000


@needs_install
def test_lockstep_over_a_faulty_link_runs_every_period_once_and_counts_what_was_bad(tmp_path: Path) -> None:
    from pneumatic_arc.rig.link.relay import Faults, FaultyRelay

    scenario = short_file(tmp_path, 1.2)
    steps = int(1.2 * STEPS_PER_S)
    faults = Faults(loss=0.03, corrupt=0.02, duplicate=0.03, reorder=0.03, delay=0.02)
    with target_process('--mode', 'lockstep', '--periods', str(steps), '--stats', str(tmp_path / 't.json')) as (
            proc, address), FaultyRelay(address, faults, seed=4) as relay:
        result = _experiment(scenario, relay.address, tmp_path / 'bag')
        assert proc.wait(timeout=10) == 0
    target = _stats(tmp_path / 't.json')
    print(f'lockstep through the faulty relay {relay.counts}: the C target counted {target["bad_datagrams"]} bad, '
          f'{target["stale_commands"]} stale')
    assert min(relay.counts.values()) > 0   # every kind of fault happened
    to_target, _ = relay.directions
    assert target['end'] == 'finished'
    assert target['periods'] == target['commands_applied'] == steps   # L3: a lost datagram costs time, never a period
    # a flipped bit never passes the CRC-32 (a HELLO corrupted before the session counts outside it, N6)
    assert target['bad_datagrams'] + target['bad_datagrams_outside_session'] == to_target['corrupted']
    assert target['stale_commands'] >= to_target['duplicated'] - to_target['corrupted']   # C3: applied once
    _the_targets_stats_reached_the_bag(result, target)
    _evaluate(tmp_path / 'bag')


@needs_install
@pytest.mark.slow
@pytest.mark.serial
def test_real_time_over_a_faulty_link_drops_what_is_bad_and_never_trips_the_watchdog(tmp_path: Path) -> None:
    from pneumatic_arc.rig.link.relay import Faults, FaultyRelay

    scenario = short_file(tmp_path, 3.0, motion_end_s=2.5)
    steps = int(3.0 * STEPS_PER_S)
    faults = Faults(loss=0.02, corrupt=0.01, duplicate=0.02, reorder=0.02, delay=0.01, delay_s=0.003)
    # a 200 ms watchdog: these faults leave gaps of a few ms, so a trip would be theirs, not a bridge
    # stalled by this shared machine
    with target_process('--mode', 'realtime', '--periods', str(steps), '--watchdog-ms', '200', '--stats',
                        str(tmp_path / 't.json')) as (proc, address), FaultyRelay(address, faults, seed=11) as relay:
        result = _experiment(scenario, relay.address, tmp_path / 'bag', '--mode', 'realtime', '--compose',
                             '--bridge-param', 'command_timeout_s=0.2')
        assert proc.wait(timeout=10) == 0
    target = _stats(tmp_path / 't.json')
    to_target, _ = relay.directions
    print(f'real time through the faulty relay (to the target {to_target}): {target["missed_periods"]} of '
          f'{target["periods"]} missed, {target["watchdog_trips"]} watchdog trips')
    assert target['end'] == 'finished' and target['periods'] == steps
    assert target['bad_datagrams'] + target['bad_datagrams_outside_session'] == to_target['corrupted']
    assert target['watchdog_trips'] == 0 and target['safe_state_periods'] == 0
    assert target['stale_commands'] >= to_target['duplicated'] - to_target['corrupted']
    _the_targets_stats_reached_the_bag(result, target)
    _evaluate(tmp_path / 'bag')


@needs_install
def test_a_hello_the_target_refuses_stops_the_session_with_the_targets_sentence(tmp_path: Path) -> None:
    """H2 and H5 end to end: the bridge asks for 1 ms, this target samples every 2 ms."""
    scenario = short_file(tmp_path, 1.2)
    with target_process('--mode', 'realtime', '--period-ns', '2000000') as (proc, address):
        done = subprocess.run([sys.executable, '-m', 'pneumatic_arc.cli', 'experiment', str(scenario), '--controller',
                               'arc', '--mode', 'realtime', '--rig', f'udp://{address[0]}:{address[1]}', '--bag',
                               str(tmp_path / 'bag'), '--quiet'], cwd=ROOT, capture_output=True, text=True, timeout=120)
        assert proc.poll() is None   # it opened nothing and serves on
    assert done.returncode != 0
    assert 'this target samples every 2000000 ns' in done.stderr, done.stderr[-2000:]


@pytest.mark.parametrize(('args', 'says'), [
    (['--watchdog-ms', '0'], '--watchdog-ms takes an integer within 1..1000 ms'),
    (['--period-ns', '1000000', '--watchdog-ms', '1', '--period-ns', '2000000'], 'at least one period'),
    (['--listen', 'no-such-host.invalid:5800'], '--listen names no IPv4 address'),
    (['--mode', 'sometimes'], '--mode takes realtime, lockstep or any'),
    (['--max-pressure-pa', '5'], '--max-pressure-pa takes 0 (no limit) or a pressure'),
    (['--realtime-priority', '99'], '--realtime-priority takes an integer within 0..98'),
    (['--stats', '/nonexistent/folder/t.json'], 'cannot write the statistics file /nonexistent/folder/t.json'),
    (['--frequency', '1'], "unknown option or missing value '--frequency'"),
])
def test_a_bad_option_is_one_sentence_and_exit_2(args: list[str], says: str) -> None:
    build()
    done = subprocess.run([str(TARGET), '--listen', '127.0.0.1:0', *args], capture_output=True, text=True, timeout=10)
    assert done.returncode == 2 and done.stdout == ''
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('parc-target: ') and says in lines[0], done.stderr


@pytest.mark.serial
def test_the_bare_loop_measures_its_lateness_against_absolute_deadlines() -> None:
    build()
    done = subprocess.run([str(BARE_LOOP), '--seconds', '1', '--json'], capture_output=True, text=True, timeout=30)
    assert done.returncode == 0, done.stderr
    figures = json.loads(done.stdout)
    assert 900 <= figures['wakeups'] <= 1000   # a wake-up later than a period skips the deadlines it slept through
    assert 0 <= figures['lateness_p50_us'] <= figures['lateness_p99_us'] <= figures['lateness_max_us']

"""The bridge's session logic without ROS (:class:`~pneumatic_arc.rig.bridge.session.Bridge`): readings, commands and
time in; what it publishes and what it writes to the rig out, checked against a recording backend and output."""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Any

import pytest
from graph_support import SHORT

from pneumatic_arc.experiment import scenario
from pneumatic_arc.rig.bridge.backend import Backend, LinkSetup, Reading, TargetInfo
from pneumatic_arc.rig.bridge.params import BridgeParams
from pneumatic_arc.rig.bridge.session import FINAL_GRACE_S, Bridge
from pneumatic_arc.rig.link import protocol as p

PERIODS = 20


class Out:
    """The node's side, recorded: every sample published (index, status), every rig/info, every log line."""

    def __init__(self) -> None:
        self.samples: list[tuple[int, int]] = []
        self.resent = 0
        self.infos: list[dict[str, Any] | None] = []
        self.lines: list[tuple[str, str]] = []
        self.connected = True

    def sample(self, reading: Reading, status: int, stamp_ns: int) -> None:
        self.samples.append((reading.index, status))

    def resend(self) -> None:
        self.resent += 1

    def info(self, stats: dict[str, Any] | None) -> None:
        self.infos.append(stats)

    def log(self, level: str, text: str, *, in_loop: bool = False) -> None:
        self.lines.append((level, text))

    def graph_connected(self) -> bool:
        return self.connected

    def housekeeping(self) -> None:
        pass

    def statistics(self) -> dict[str, Any]:
        return {}


class Recording(Backend):
    """A rig that hands over the readings it is given and records every write."""

    periods = PERIODS
    rig_ends_session = False

    def __init__(self) -> None:
        super().__init__()
        self.readings: list[Reading] = []
        self.written: list[tuple[int, float, float, bool]] = []
        self.started = False
        self.ended = False

    def open(self, setup: LinkSetup) -> TargetInfo:
        return TargetInfo('recording', setup.period_s, setup.watchdog_s, self.periods, 0.0, 10.0, None)

    def start(self) -> None:
        self.started = True

    def give(self, index: int, pressure_b_pa: float = 3.0e5, status: int = 0, *, pressure_a_pa: float = 2.0e5,
             position_m: float = 0.1) -> None:
        self.readings.append(Reading(index, index * 1_000_000, pressure_a_pa, pressure_b_pa, 6.0e5, position_m, 0.0,
                                     status))

    def read(self) -> Reading | None:
        return self.readings.pop(0) if self.readings else None

    def write(self, index: int, valve_a_v: float, valve_b_v: float, *, safe: bool = False) -> None:
        self.written.append((index, valve_a_v, valve_b_v, safe))

    def end(self) -> None:
        self.ended = True
        super().end()

    def close(self) -> None:
        pass


def short_text() -> str:
    """The graph tests' short step scenario cut to PERIODS periods."""
    return (SHORT.replace('duration: 1.2', f'duration: {PERIODS / 1000}').replace('end_s: 1.1', 'end_s: 0.015')
            .replace('start_s: 0.5', 'start_s: 0.01').replace('time_s: 0.2', 'time_s: 0.005')
            .replace('start_s: 0.1', 'start_s: 0.002'))


@pytest.fixture
def short(tmp_path: Path) -> scenario.Scenario:
    path = tmp_path / 'short.yaml'
    path.write_text(short_text())
    return scenario.load(path)


def bridge_for(sc: scenario.Scenario, cls: type[Recording] = Recording, **params: Any) -> tuple[Bridge, Out, Any]:
    """A bridge configured with a backend of ``cls`` (as if installed as ``sim``), activated, the graph connected."""
    out = Out()
    bridge = Bridge(BridgeParams(**params), sc, out)
    bridge.backend_class = cls
    bridge.configure(lambda: None)
    bridge.activate()
    bridge.on_deadline()  # the graph is connected: the rig starts
    assert isinstance(bridge.backend, cls)
    return bridge, out, bridge.backend


def answer(bridge: Bridge, k: int, u_a: float = 1.0, u_b: float = 6.0) -> None:
    """Both valves' commands for sample k, received now (wall clock, as the middleware stamps them)."""
    bridge.command('a', k * bridge.period_ns, u_a, time.time_ns())
    bridge.command('b', k * bridge.period_ns, u_b, time.time_ns())


def test_lockstep_pairs_both_commands_and_finishes_on_the_last_step(short: scenario.Scenario) -> None:
    bridge, out, backend = bridge_for(short)
    assert backend.started
    for k in range(PERIODS):
        backend.give(k)
        bridge.pump()
        bridge.command('a', k * bridge.period_ns, 1.0, time.time_ns())
        assert len(backend.written) == k  # one half of the pair: nothing goes to the rig
        bridge.command('b', k * bridge.period_ns, 6.0 + k * 0.01, time.time_ns())
    assert [w[0] for w in backend.written] == list(range(PERIODS))
    assert backend.written[3] == (3, 1.0, pytest.approx(6.03), False)
    assert [index for index, _ in out.samples] == list(range(PERIODS))
    assert bridge.finished and out.infos[-1] is not None and out.infos[-1]['steps'] == PERIODS


def test_a_command_for_a_sample_already_answered_never_reaches_the_rig(short: scenario.Scenario) -> None:
    bridge, _, backend = bridge_for(short)
    backend.give(0)
    bridge.pump()
    answer(bridge, 0)
    answer(bridge, 0, 9.0, 9.0)  # a re-sent step's late duplicate
    assert backend.written == [(0, 1.0, 6.0, False)]


def test_a_rig_that_ends_the_session_itself_gets_its_grace_and_one_of_n_0_is_ended_by_the_bridge(
        short: scenario.Scenario, monkeypatch: pytest.MonkeyPatch) -> None:
    class EndsItself(Recording):
        rig_ends_session = True

    bridge, out, backend = bridge_for(short, EndsItself)
    for k in range(PERIODS):
        backend.give(k)
        bridge.pump()
        answer(bridge, k)
    assert not bridge.finished  # its account (STATS, BYE) is due within FINAL_GRACE_S
    answered_at = bridge.times.last_step_answered_at
    assert answered_at is not None
    monkeypatch.setattr('time.monotonic', lambda: answered_at + FINAL_GRACE_S + 0.1)
    bridge.times.housekeeping_due = 0.0
    bridge.on_deadline()
    assert bridge.finished and ('warning', f'no end of session from the rig within {FINAL_GRACE_S} s of the last '
                                           'command') in out.lines

    class UntilBye(Recording):
        periods = 0

    bridge, _, until_bye = bridge_for(short, UntilBye)
    for k in range(PERIODS):
        until_bye.give(k)
        bridge.pump()
        answer(bridge, k)
    assert until_bye.ended and bridge.finished


def test_real_time_stale_commands_put_the_valves_in_the_safe_state_and_count_it(
        short: scenario.Scenario, monkeypatch: pytest.MonkeyPatch) -> None:
    bridge, out, backend = bridge_for(short, mode='realtime')
    now = [100.0]
    monkeypatch.setattr('time.monotonic', lambda: now[0])
    backend.give(0)
    bridge.pump()
    answer(bridge, 0)
    backend.give(1)
    now[0] += 0.001
    bridge.pump()
    answer(bridge, 1)
    now[0] += BridgeParams().command_timeout_s + 0.001  # the graph falls silent longer than command_timeout_s
    backend.give(2)
    bridge.pump()
    safe = BridgeParams().safe_voltage_v
    assert backend.written[-1] == (2, safe, safe, True)
    assert bridge.counts.safe_periods == 1 and bridge.counts.missing == 0  # sample 1's answer came in time
    backend.give(3)
    bridge.pump()  # the safe state's own answer shows in the next sample's status
    assert out.samples[-1][1] & p.STATUS_SAFE_STATE
    assert bridge.counts.safe_periods == 2 and bridge.counts.missing == 1  # nothing answered sample 2
    now[0] += 0.001
    answer(bridge, 3)  # commands again: the next sample is no longer answered with the safe state
    backend.give(4)
    bridge.pump()
    assert backend.written[-1] == (3, 1.0, 6.0, False) and bridge.counts.safe_periods == 2


def test_above_the_limit_valve_b_vents_and_the_sample_says_so(short: scenario.Scenario) -> None:
    limit = BridgeParams().max_pressure_b_pa
    bridge, out, backend = bridge_for(short)
    backend.give(0, pressure_b_pa=limit + 1e4)
    bridge.pump()
    answer(bridge, 0, 1.0, 8.0)
    assert backend.written[-1] == (0, 1.0, 0.0, False)  # chamber B to exhaust, whatever was commanded
    assert bridge.diagnose_now and bridge.guards.b.episodes == 1
    backend.give(1, pressure_b_pa=limit + 1e4)
    bridge.pump()
    assert out.samples[-1][1] & p.STATUS_VENTING
    assert bridge.health()[0] == 2


def test_an_orderly_stop_in_lockstep_answers_the_waiting_sample_safe_and_ends_once_a_sample_shows_it(
        short: scenario.Scenario) -> None:
    bridge, _, backend = bridge_for(short)
    for k in range(3):
        backend.give(k)
        bridge.pump()
        if k < 2:
            answer(bridge, k)
    bridge.request_stop()
    safe = BridgeParams().safe_voltage_v
    assert backend.written[-1] == (2, safe, safe, True) and bridge.counts.safe_periods == 1
    assert not bridge.finished
    backend.give(3, status=p.STATUS_SAFE_STATE)
    bridge.pump()
    assert backend.ended and bridge.finished and bridge.stats()['stopped']


def test_a_lost_link_ends_the_session_with_its_reason_and_exit_status_1(short: scenario.Scenario) -> None:
    bridge, out, backend = bridge_for(short)
    backend.give(0)
    bridge.pump()
    backend.failure = 'the rig target at udp://10.0.0.2:5800 has been silent for 1.0 s'
    bridge.pump()
    assert bridge.finished and bridge.exit_status == 1 and bridge.diagnose_now
    assert bridge.health() == (2, backend.failure, bridge.health()[2])
    assert out.infos[-1] is not None and out.infos[-1]['failure'] == backend.failure


def test_what_a_backend_can_do_is_read_from_its_class(short: scenario.Scenario) -> None:
    from pneumatic_arc.rig.bridge.sim import SimBackend
    from pneumatic_arc.rig.bridge.udp import UdpBackend

    out = Out()
    sim = Bridge(BridgeParams(mode='realtime'), short, out)
    udp = Bridge(BridgeParams(mode='realtime', backend='udp', rig_address='udp://127.0.0.1:5800'), short, out)
    assert sim.backend_class is SimBackend and sim.takes_commands_at_deadlines
    assert udp.backend_class is UdpBackend and not udp.takes_commands_at_deadlines and UdpBackend.waits
    with pytest.raises(ValueError, match=r"plant_node: rig_address 'udp://10\.0\.0:5800': 10\.0\.0 is not an IPv4"):
        Bridge(BridgeParams(backend='udp', rig_address='udp://10.0.0:5800'), short, out)


def test_the_bridge_needs_no_ros() -> None:
    import subprocess

    code = ('import sys, pneumatic_arc.rig.bridge.session, pneumatic_arc.rig.check; '
            'print(sorted(m for m in sys.modules if m.startswith("rclpy")))')
    done = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, check=True, timeout=60)
    assert done.stdout.strip() == '[]'


def test_real_time_with_n_0_a_sample_past_the_last_step_ends_the_session(short: scenario.Scenario) -> None:
    """B8: an overrun that skips the last step's sample (R4) ends the session at the first sample past it; the
    rig, which runs until BYE, would otherwise send samples for ever to a bridge waiting for that step."""
    class UntilBye(Recording):
        periods = 0

    bridge, out, backend = bridge_for(short, UntilBye, mode='realtime')
    for k in range(PERIODS - 1):
        backend.give(k)
        bridge.pump()
        answer(bridge, k)
    assert not backend.ended
    backend.give(PERIODS)  # sample PERIODS - 1 never came
    bridge.pump()
    assert backend.ended and bridge.finished
    assert [index for index, _ in out.samples] == list(range(PERIODS - 1))  # nothing past the session published

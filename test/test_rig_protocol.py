"""The rig protocol and the reference target: the datagrams against the byte table of
docs/rig_protocol.md, the target against a peer written from that document (struct and zlib only)."""

from __future__ import annotations

import contextlib
import itertools
import math
import socket
import struct
import threading
import time
import zlib
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from plant_sim.param_spec import ParameterError
from pneumatic_arc import strict_json
from pneumatic_arc.experiment import scenario
from pneumatic_arc.rig.bridge.backend import LinkSetup, RigError
from pneumatic_arc.rig.bridge.params import BridgeParams
from pneumatic_arc.rig.bridge.sim import SimBackend
from pneumatic_arc.rig.bridge.udp import UdpBackend
from pneumatic_arc.rig.link import protocol as p
from pneumatic_arc.rig.link.address import parse_address, resolve_address
from pneumatic_arc.rig.target import ReferenceTarget, TargetConfig

ROOT = Path(__file__).resolve().parents[1]
SHORT = ((ROOT / 'config' / 'scenarios' / 'sine_moving.yaml').read_text().replace('duration: 10.0', 'duration: 0.6')
         .replace('start_s: 4.0', 'start_s: 0.2').replace('end_s: 7.0', 'end_s: 0.5'))


def _doc_datagram(kind: int, payload: bytes, *, version: int = 2, sequence: int = 0) -> bytes:
    """A datagram built from the document's header table alone: magic, u16 version, u8 type, u8 flags,
    u32 sequence, payload, u32 CRC-32 of all before it; little-endian."""
    body = b'PARC' + struct.pack('<HBBI', version, kind, 0, sequence) + payload
    return body + struct.pack('<I', zlib.crc32(body))


def test_sizes_are_the_documented_ones() -> None:
    # docs/rig_protocol.md: HELLO 48, WELCOME 88, REFUSE 88, START 20, SAMPLE 96, COMMAND 44, BYE 24, STATS 60 bytes
    assert {k.name: v for k, v in p.SIZES.items()} == {
        'HELLO': 48, 'WELCOME': 88, 'REFUSE': 88, 'START': 20, 'SAMPLE': 96, 'COMMAND': 44, 'BYE': 24, 'STATS': 60}


def test_a_sample_built_from_the_document_decodes_to_its_values() -> None:
    # SAMPLE payload: u32 session, u32 index, u64 target time [ns], 5 x f64 (p_a, p_b, p_s [Pa abs], x [m],
    # v [m/s]), u32 status, i32 applied index, 2 x f64 applied voltages [V]
    payload = struct.pack('<IIQdddddIidd', 77, 12, 12_000_000, 2.5e5, 3.1e5, 5.5e5, 0.12, -0.3, 1 | 32, -1, 5.0, 5.0)
    seq, d = p.decode(_doc_datagram(5, payload, sequence=9))
    assert seq == 9
    assert d == p.Sample(77, 12, 12_000_000, 2.5e5, 3.1e5, 5.5e5, 0.12, -0.3, 33, -1, 5.0, 5.0)
    command = struct.pack('<IIddB3x', 77, 12, 4.25, 6.5, 0)
    assert p.encode(p.Command(77, 12, 4.25, 6.5, 0), 3) == _doc_datagram(6, command, sequence=3)


@pytest.mark.parametrize('datagram', [
    p.Hello(1, p.Mode.REALTIME, 1_000_000, 50, 5.0, 5.0),
    p.Welcome(1, 1_000_000, 50, 10_000, 0.0, 10.0, 9e5, 'a target'),
    p.Refuse(0, p.Refusal.VERSION, 2, 'speaks version 2'), p.Start(1),
    p.Sample(1, 2, 3, 1.0, 2.0, 3.0, 4.0, 5.0, 6, 7, 8.0, 9.0), p.Command(1, 2, 3.0, 4.0, 1),
    p.Bye(1, p.ByeReason.FINISHED), p.Stats(1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11)])
def test_every_datagram_round_trips_and_a_flipped_bit_is_caught(datagram: p.Datagram) -> None:
    data = p.encode(datagram, 41)
    assert p.decode(data) == (41, datagram)
    for i in range(len(data)):
        flipped = data[:i] + bytes([data[i] ^ 0x10]) + data[i + 1:]
        with pytest.raises(p.ProtocolError):
            p.decode(flipped)


def test_another_version_is_named() -> None:
    with pytest.raises(p.VersionError, match='version 3, this side speaks version 2'):
        p.decode(_doc_datagram(1, bytes(32), version=3))


@settings(max_examples=400, deadline=None)
@given(st.binary(max_size=200))
def test_random_bytes_never_raise_anything_but_a_protocol_error(data: bytes) -> None:
    with contextlib.suppress(p.ProtocolError):
        p.decode(data)


@settings(max_examples=300, deadline=None)
@given(st.sampled_from(sorted(p.Kind)), st.binary(min_size=0, max_size=120))
def test_a_valid_checksum_over_any_payload_never_raises_anything_else(kind: p.Kind, payload: bytes) -> None:
    with contextlib.suppress(p.ProtocolError):
        p.decode(_doc_datagram(int(kind), payload))


def test_rig_addresses() -> None:
    assert parse_address('udp://10.0.0.2:5800') == ('10.0.0.2', 5800)
    for bad in ('udp://host', 'tcp//x:1', 'udp://:5800', 'udp://h:99999'):
        with pytest.raises(ValueError, match='udp://HOST:PORT'):
            parse_address(bad)


def test_a_rig_address_resolves_to_an_ipv4_address_or_says_why_not() -> None:
    assert resolve_address('udp://10.0.0.2:5800') == ('10.0.0.2', 5800)
    assert resolve_address('udp://localhost:5800') == (socket.gethostbyname('localhost'), 5800)
    for bad, why in (('udp://256.1.1.1:5800', r"'udp://256\.1\.1\.1:5800': 256\.1\.1\.1 is not an IPv4 address"),
                     ('udp://1.2.3:5800', r'1\.2\.3 is not an IPv4 address'),  # inet_aton would take it as 1.2.0.3
                     ('udp://nonexistent.invalid:5800', r'the host name nonexistent\.invalid does not resolve to an '
                                                        r'IPv4 address'),
                     ('udp://[::1]:5800', r'::1 is an IPv6 address; the rig link is IPv4')):
        with pytest.raises(ValueError, match=why):
            resolve_address(bad)


@pytest.mark.parametrize(('change', 'says'), [
    ({'max_pressure_pa': math.nan}, 'max_pressure_pa must be finite, not nan'),
    ({'max_pressure_pa': math.inf}, 'max_pressure_pa must be finite, not inf'),
    ({'max_pressure_pa': -1.0}, 'max_pressure_pa = -1 Pa abs is impossible: it must be >= 120000'),
    ({'max_pressure_pa': 5e9}, 'max_pressure_pa = 5e[+]09 Pa abs is impossible: it must be <= 1e[+]08'),
    ({'watchdog_ms': 0}, 'watchdog_ms = 0 ms is impossible: it must be >= 1'),
    ({'watchdog_ms': 5000}, 'watchdog_ms = 5000 ms is impossible: it must be <= 1000'),
    ({'mode': 'fast'}, "mode must be 'lockstep' or 'realtime', not 'fast'"),
])
def test_the_targets_limits_follow_the_bridges_rules(change: dict[str, Any], says: str) -> None:
    with pytest.raises(ParameterError, match=f'^rig-target: {says}'):
        TargetConfig(**change)
    bridge = {'max_pressure_pa': 'max_pressure_b_pa', 'watchdog_ms': 'command_timeout_s'}.get(next(iter(change)))
    if bridge is not None and 'finite' in says:  # the same rule refuses the bridge's limit
        with pytest.raises(ParameterError, match=r'must be finite'):
            BridgeParams(**{bridge: next(iter(change.values()))})


def test_the_targets_limits_against_its_scenario(tmp_path: Path) -> None:
    path = tmp_path / 'slow.yaml'
    path.write_text(SHORT.replace('control_rate: 1000.0', 'control_rate: 100.0'))
    slow = scenario.load(path)
    with pytest.raises(ParameterError, match=r'watchdog_ms = 5 ms must be at least one period \(10 ms\)'):
        TargetConfig(watchdog_ms=5).check_against(slow)
    top = slow.plant.ambient_pressure_pa + slow.plant.pressure_sensor_range_pa
    with pytest.raises(ParameterError, match=r'max_pressure_pa = .* is at or above what the pressure sensor can read'):
        TargetConfig(max_pressure_pa=top).check_against(slow)
    TargetConfig(watchdog_ms=10, max_pressure_pa=top - 1.0).check_against(slow)


def test_rig_target_refuses_a_limit_that_is_not_one_before_it_listens(tmp_path: Path) -> None:
    """``rig-target --max-pressure-pa nan`` served a whole session whose hard limit never tripped."""
    import subprocess
    import sys

    path = tmp_path / 'short.yaml'
    path.write_text(SHORT)
    for value in ('nan', '-1', 'inf', '5e9'):
        done = subprocess.run([sys.executable, '-m', 'pneumatic_arc.cli', 'rig-target', str(path), '--listen',
                               '127.0.0.1:0', '--max-pressure-pa', value], capture_output=True, text=True, timeout=60)
        assert done.returncode == 2 and 'listening' not in done.stdout, (value, done.stdout, done.stderr)
        assert done.stderr.startswith('pneumatic-arc: error: --max-pressure-pa'), done.stderr


def test_a_rig_without_a_hard_limit_of_its_own_says_none_not_zero(tmp_path: Path) -> None:
    """WELCOME's 0 means no limit: rig/info and the statistics say null."""
    fake = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    fake.bind(('127.0.0.1', 0))

    def answer() -> None:
        data, addr = fake.recvfrom(2048)
        hello = p.decode(data)[1]
        assert isinstance(hello, p.Hello)
        fake.sendto(p.encode(p.Welcome(hello.session, hello.period_ns, hello.watchdog_ms, 10, 0.0, 10.0, 0.0,
                                       'a rig with no limit'), 0), addr)

    threading.Thread(target=answer, daemon=True).start()
    backend = UdpBackend(fake.getsockname(), open_timeout_s=2.0)
    info = backend.open(LinkSetup('realtime', 0.001, 0.05, 5.0))
    backend.close()
    fake.close()
    assert info.max_pressure_pa is None
    assert '"max_pressure_pa": null' in strict_json.dumps(info.as_dict())
    path = tmp_path / 'short.yaml'
    path.write_text(SHORT)
    sim = SimBackend(scenario.load(path), -1)  # the simulator in the bridge has none either
    assert sim.open(LinkSetup('lockstep', 0.001, 0.05, 5.0)).as_dict()['max_pressure_pa'] is None


# --- the reference target against a peer written from the document ------------------------------

@contextmanager
def _target(tmp_path: Path, mode: str, watchdog_ms: int = 50, duration_s: float = 0.6,
            **config: Any) -> Iterator[tuple[tuple[str, int], dict[str, Any]]]:
    path = tmp_path / 'short.yaml'
    path.write_text(SHORT.replace('duration: 0.6', f'duration: {duration_s}'))
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(('127.0.0.1', 0))
    target = ReferenceTarget(scenario.load(path), sock, TargetConfig(**{
        'mode': mode, 'watchdog_ms': watchdog_ms, 'session_timeout_s': 3.0, **config}))
    out: dict[str, Any] = {}
    thread = threading.Thread(target=lambda: out.update(target.serve()), daemon=True)
    thread.start()
    try:
        yield sock.getsockname(), out
    finally:
        thread.join(timeout=15)
        sock.close()
    assert not thread.is_alive()


class Peer:
    """A bridge written from the document: struct and zlib only."""

    def __init__(self, address: tuple[str, int]) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.connect(address)
        self.sock.settimeout(2.0)
        self.seq = 0

    def send(self, kind: int, payload: bytes) -> None:
        self.sock.send(_doc_datagram(kind, payload, sequence=self.seq))
        self.seq += 1

    def receive(self) -> tuple[int, bytes]:
        data = self.sock.recv(2048)
        assert zlib.crc32(data[:-4]) == struct.unpack_from('<I', data, len(data) - 4)[0]
        return data[6], data[12:-4]

    def hello(self, session: int, mode: int, *, watchdog_ms: int = 20, safe_v: float = 5.0) -> tuple[int, bytes]:
        """HELLO at 1 kHz; the answer (type, payload)."""
        self.send(1, struct.pack('<IB3xIIdd', session, mode, 1_000_000, watchdog_ms, safe_v, safe_v))
        return self.receive()

    def until(self, kind: int) -> list[tuple[int, bytes]]:
        """Every datagram received up to and with the first of type ``kind``."""
        got = [self.receive()]
        while got[-1][0] != kind:
            got.append(self.receive())
        return got

    def closing(self) -> list[tuple[float, int, bytes]]:
        """The target's closing datagrams (X3: STATS and BYE, three times), with their arrival times."""
        got: list[tuple[float, int, bytes]] = []
        while sum(kind == 7 for _, kind, _ in got) < 3:
            kind, payload = self.receive()
            if kind in (7, 8):
                got.append((time.monotonic(), kind, payload))
        return got

    def close(self) -> None:
        self.sock.close()


def test_lockstep_target_runs_every_period_once_and_counts_bad_datagrams(tmp_path: Path) -> None:
    with _target(tmp_path, 'lockstep') as (address, stats):
        peer = Peer(address)
        peer.sock.send(b'not a datagram')  # before the session: counted
        peer.send(1, struct.pack('<IB3xIIdd', 5, 1, 1_000_000, 20, 5.0, 5.0))
        kind, payload = peer.receive()
        assert kind == 2
        session, period_ns, watchdog_ms, periods = struct.unpack_from('<IIII', payload)
        assert (session, period_ns, watchdog_ms, periods) == (5, 1_000_000, 20, 600)
        peer.send(4, struct.pack('<I', 5))
        seen: list[int] = []
        summary: tuple[int, ...] = ()
        while True:
            kind, payload = peer.receive()
            if kind in (7, 8):  # STATS, then BYE: the session is over
                summary = struct.unpack('<11I', payload) if kind == 8 else summary
                break
            _, index = struct.unpack_from('<II', payload)
            if not seen or index != seen[-1]:
                seen.append(index)
                if index == 100:
                    continue  # no answer the first time: the target must send sample 100 again, not move on
            peer.send(6, struct.pack('<IIddB3x', 5, index, 0.0, 5.5, 0))
        peer.close()
    assert seen == list(range(600))
    assert stats['periods'] == 600 and stats['commands_applied'] == 600 and stats['end'] == 'finished'
    # STATS (docs: session, periods, commands applied, missed, safe, trips, bad, stale, overruns, p50, p99 [µs])
    assert summary[:7] == (5, 600, 600, 0, 0, 0, stats['bad_datagrams'])
    assert summary[9] == round(1e3 * stats['latency_p50_ms'])
    # N6: the bad datagram came before the session: in no session's STATS
    assert stats['bad_datagrams'] == 0 and stats['bad_datagrams_outside_session'] == 1


@pytest.mark.serial
def test_real_time_target_goes_safe_within_its_watchdog_when_the_bridge_goes_silent(tmp_path: Path) -> None:
    with _target(tmp_path, 'realtime', watchdog_ms=20) as (address, stats):
        peer = Peer(address)
        peer.send(1, struct.pack('<IB3xIIdd', 9, 0, 1_000_000, 20, 5.0, 5.0))
        assert peer.receive()[0] == 2
        peer.send(4, struct.pack('<I', 9))
        statuses: list[tuple[int, int, int]] = []
        while True:
            kind, payload = peer.receive()
            if kind in (7, 8):  # STATS, then BYE: the session is over
                break
            index = struct.unpack_from('<II', payload)[1]
            status, applied = struct.unpack_from('<Ii', payload, 56)
            statuses.append((index, status, applied))
            if index < 200:  # then silence, as a killed bridge
                peer.send(6, struct.pack('<IIddB3x', 9, index, 0.0, 6.0, 0))
        peer.close()
    assert stats['watchdog_trips'] == 1
    # the watchdog, plus at most one period to the next tick and that tick's own lateness past its deadline
    # (a loaded machine's, which the target measures: 3.4 ms once in a fresh clone's make test)
    trip = stats['watchdog_trip_at'][0]
    assert trip['reaction_ms'] == pytest.approx(stats['watchdog_reaction_ms_max'], abs=1e-3)
    assert 20.0 <= stats['watchdog_reaction_ms_max'] <= 20.0 + 1.0 + trip['late_ms'] + 0.01
    safe = [i for i, status, applied in statuses if status & p.STATUS_WATCHDOG]
    assert safe and all(status & p.STATUS_SAFE_STATE and applied == -1 for i, status, applied in statuses
                        if i in set(safe))
    # from 20 ms after the last command to the end, every sample says the watchdog holds the valves (a late
    # period of the target may skip an index, never the flag)
    assert 200 + 19 <= safe[0] <= 200 + 23 and safe == [i for i, _, _ in statuses if i >= safe[0]]
    assert stats['safe_state_periods'] == 600 - (safe[0] - 1)


def test_target_refuses_another_version_and_the_bridge_names_both(tmp_path: Path) -> None:
    with _target(tmp_path, 'lockstep') as (address, stats):
        peer = Peer(address)
        peer.sock.send(_doc_datagram(1, struct.pack('<IB3xIIdd', 5, 1, 1_000_000, 20, 5.0, 5.0), version=1))
        kind, payload = peer.receive()  # H7: REFUSE reason 1, session 0, in the target's version
        session, reason, version = struct.unpack_from('<IBxH', payload)
        assert (kind, session, reason, version) == (3, 0, 1, 2)
        peer.close()
        # then a bridge opens the session properly and ends it at once
        backend = UdpBackend(address)
        info = backend.open(LinkSetup('lockstep', 0.001, 0.02, 5.0))
        assert info.periods == 600 and info.identity.startswith('pneumatic_arc rig-target')
        backend.close()
    assert stats['end'] == 'stopped' and stats['bad_datagrams_outside_session'] == 1


def test_target_refuses_a_watchdog_longer_than_its_own(tmp_path: Path) -> None:
    with _target(tmp_path, 'realtime', watchdog_ms=20) as (address, stats):
        backend = UdpBackend(address, open_timeout_s=2.0)
        with pytest.raises(RigError, match='watchdog 50 ms is outside'):
            backend.open(LinkSetup('realtime', 0.001, 0.05, 5.0))
        backend.close()
        ok = UdpBackend(address)
        ok.open(LinkSetup('realtime', 0.001, 0.02, 5.0))
        ok.close()
    assert stats['end'] == 'stopped'




# --- the reference target against the document's session rules ----------------------------------

def _lockstep_answers(peer: Peer, session: int, last: int, first: int = 0) -> None:
    """Answer samples ``first``..``last`` (lockstep: each once, as it comes)."""
    answered = first - 1
    while answered < last:
        kind, payload = peer.receive()
        assert kind == 5
        index = struct.unpack_from('<II', payload)[1]
        if index == answered + 1:
            peer.send(6, struct.pack('<IIddB3x', session, index, 0.0, 5.5, 0))
            answered = index


def test_a_repeated_hello_gets_the_same_welcome_and_changes_nothing(tmp_path: Path) -> None:
    """H6: the keep-alive HELLO of the open session is answered with the same WELCOME; the newest valid command
    stays what it was, so an old command that comes after it is still stale (C3)."""
    with _target(tmp_path, 'lockstep') as (address, stats):
        peer = Peer(address)
        kind, welcome = peer.hello(5, 1)
        assert kind == 2
        peer.send(4, struct.pack('<I', 5))
        _lockstep_answers(peer, 5, 9)
        peer.send(1, struct.pack('<IB3xIIdd', 5, 1, 1_000_000, 20, 5.0, 5.0))
        again = [payload for kind, payload in peer.until(2) if kind == 2]
        assert again == [welcome]
        peer.send(6, struct.pack('<IIddB3x', 5, 9, 0.0, 5.5, 0))  # sample 9's answer again: a duplicate
        _lockstep_answers(peer, 5, 599, first=10)
        peer.closing()
        peer.close()
    assert stats['end'] == 'finished' and stats['commands_applied'] == 600 and stats['stale_commands'] == 1


@pytest.mark.serial
def test_the_bridges_bye_is_answered_with_stats_and_bye_three_times_10_ms_apart(tmp_path: Path) -> None:
    """S5, X1, X3: BYE from the bridge ends the session; the target sends its STATS and BYE 1 three times."""
    with _target(tmp_path, 'lockstep') as (address, stats):
        peer = Peer(address)
        peer.hello(6, 1)
        peer.send(4, struct.pack('<I', 6))
        _lockstep_answers(peer, 6, 49)
        peer.send(7, struct.pack('<IB3x', 6, 1))
        closing = peer.closing()
        peer.close()
    assert [kind for _, kind, _ in closing] == [8, 7, 8, 7, 8, 7]
    byes = [(at, struct.unpack_from('<IB', payload)) for at, kind, payload in closing if kind == 7]
    assert all(reason == (6, 1) for _, reason in byes)
    assert all(later - earlier >= 0.008 for (earlier, _), (later, _) in itertools.pairwise(byes))
    summary = {struct.unpack('<11I', payload) for _, kind, payload in closing if kind == 8}
    assert len(summary) == 1  # the copies are the same STATS
    assert summary.pop()[:3] == (6, 50, 50) and stats['end'] == 'stopped' and stats['periods'] == 50


@pytest.mark.serial
def test_a_session_the_bridge_never_starts_ends_after_the_session_timeout_with_bye_2(tmp_path: Path) -> None:
    """S6: a bridge that goes silent after the WELCOME (it died before START): the target ends the session
    after its session timeout with STATS and BYE 2, the valves never having left the safe state."""
    with _target(tmp_path, 'realtime', session_timeout_s=2.0) as (address, stats):
        peer = Peer(address)
        peer.sock.settimeout(5.0)
        opened = time.monotonic()
        assert peer.hello(7, 0)[0] == 2
        closing = peer.closing()
        peer.close()
    assert closing[0][0] - opened >= 2.0
    assert {struct.unpack_from('<IB', payload) for _, kind, payload in closing if kind == 7} == {(7, 2)}
    assert stats['end'] == 'timeout' and stats['periods'] == 0 and stats['commands_applied'] == 0


def test_refusals_carry_the_session_and_the_reason_and_other_sessions_are_not_bad(tmp_path: Path) -> None:
    """H2's order and reasons, S2 (busy), S4 (no such session): every REFUSE carries the refused datagram's
    session. Well-formed datagrams of other sessions are answered, not counted bad; a SAMPLE sent to a
    target is (F9)."""
    with _target(tmp_path, 'realtime', watchdog_ms=20) as (address, stats):
        peer = Peer(address)

        def refusal(kind: int, payload: bytes) -> tuple[int, int]:
            assert kind == 3
            session, reason, version = struct.unpack_from('<IBxH', payload)
            assert version == p.VERSION
            return session, reason

        assert refusal(*peer.hello(21, 1)) == (21, p.Refusal.MODE)
        assert refusal(*peer.hello(22, 0, watchdog_ms=50)) == (22, p.Refusal.WATCHDOG)
        assert refusal(*peer.hello(23, 0, safe_v=11.0)) == (23, p.Refusal.SAFE_VOLTAGE)
        peer.send(6, struct.pack('<IIddB3x', 77, 0, 5.0, 5.0, 0))
        assert refusal(*peer.receive()) == (77, p.Refusal.NO_SESSION)
        assert peer.hello(9, 0)[0] == 2
        assert refusal(*peer.hello(10, 0)) == (10, p.Refusal.BUSY)
        peer.send(4, struct.pack('<I', 78))
        assert refusal(*peer.receive()) == (78, p.Refusal.NO_SESSION)
        peer.send(5, p.encode(p.Sample(9, 0, 0, 1.0, 1.0, 1.0, 0.0, 0.0, 0, -1, 5.0, 5.0), 0)[12:-4])
        peer.send(7, struct.pack('<IB3x', 9, 1))
        peer.closing()
        peer.close()
    assert stats['bad_datagrams'] == 1 and stats['bad_datagrams_outside_session'] == 0


@pytest.mark.serial
def test_real_time_sample_times_are_the_targets_clock_since_the_epoch(tmp_path: Path) -> None:
    """R1, R5, R7: sample 0 reports time 0, no command applied and the safe voltages; sample j its sensors'
    instant on the target's clock since the epoch, at least j periods; the command it reports answered an
    earlier sample."""
    with _target(tmp_path, 'realtime', watchdog_ms=20) as (address, stats):
        peer = Peer(address)
        peer.hello(11, 0, safe_v=4.5)
        peer.send(4, struct.pack('<I', 11))
        seen: list[tuple[int, int, int, int, float]] = []
        while len(seen) < 300:
            kind, payload = peer.receive()
            assert kind == 5
            _, index, time_ns = struct.unpack_from('<IIQ', payload)
            status, applied = struct.unpack_from('<Ii', payload, 56)
            seen.append((index, time_ns, status, applied, struct.unpack_from('<d', payload, 64)[0]))
            peer.send(6, struct.pack('<IIddB3x', 11, index, 0.0, 6.0, 0))
        peer.send(7, struct.pack('<IB3x', 11, 1))
        peer.closing()
        peer.close()
    assert seen[0] == (0, 0, 0, -1, 4.5)
    later = seen[1:]
    assert all(time_ns >= index * 1_000_000 for index, time_ns, _, _, _ in later)
    assert all(time_ns < (index + 1) * 1_000_000 or status & p.STATUS_OVERRUN for index, time_ns, status, _, _ in later)
    assert sum(time_ns - index * 1_000_000 for index, time_ns, _, _, _ in later) > 0  # a clock, not j x P
    assert all(0 <= applied < index for index, _, _, applied, _ in later)
    assert stats['end'] == 'stopped'


def test_the_reference_target_drops_a_datagram_of_session_0_unanswered_and_uncounted() -> None:
    """S1: only a version refusal carries session 0; a HELLO, START or COMMAND of session 0 opens nothing, is
    answered by nothing (a REFUSE of session 0 would read as a version refusal, H5) and is counted nowhere."""
    from pneumatic_arc.rig.target import TargetRules

    sent: list[p.Datagram] = []
    rules = TargetRules(TargetConfig(), period_ns=1_000_000, periods=100, send=lambda d, to: sent.append(d))
    bridge = ('127.0.0.1', 40000)
    for datagram in (p.Hello(0, p.Mode.REALTIME, 1_000_000, 50, 5.0, 5.0), p.Start(0), p.Command(0, 0, 5.0, 5.0, 0),
                     p.Bye(0, p.ByeReason.STOPPED)):
        assert rules.take(p.encode(datagram, 1), bridge, 1.0) is None
    assert sent == [] and rules.peer is None
    assert rules.stats['stale_commands'] == rules.stats['bad_datagrams'] == 0
    assert rules.stats['bad_datagrams_outside_session'] == 0

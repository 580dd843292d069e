"""The bridge's side of the rig link (``UdpBackend``, no ROS) against the document's bridge rules: fake
targets that break the handshake, change version, go silent, and the reference target for the keep-alive
and the end of a session."""

from __future__ import annotations

import socket
import struct
import threading
import time
import zlib
from pathlib import Path
from typing import Any

import pytest
from test_rig_protocol import _doc_datagram, _target

from pneumatic_arc.rig.bridge.backend import LinkSetup, RigError
from pneumatic_arc.rig.bridge.udp import UdpBackend
from pneumatic_arc.rig.link import protocol as p

pytestmark = pytest.mark.serial
"""Every test here times a session or the link against the wall clock: `make test` runs them alone."""


@pytest.mark.parametrize('version', [1, 3])
def test_bridge_refuses_a_target_of_another_version(version: int) -> None:
    fake = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    fake.bind(('127.0.0.1', 0))

    def answer() -> None:  # version 1's REFUSE: u8 reason, u16 version, 64 bytes of text
        _, addr = fake.recvfrom(2048)
        fake.sendto(_doc_datagram(3, struct.pack('<BxH64s', 1, version, b'other version'), version=version), addr)

    threading.Thread(target=answer, daemon=True).start()
    backend = UdpBackend(fake.getsockname(), open_timeout_s=2.0)
    with pytest.raises(RigError, match=f'speaks rig protocol version {version}, this bridge speaks version 2'):
        backend.open(LinkSetup('realtime', 0.001, 0.05, 5.0))
    backend.close()
    fake.close()


def test_bridge_says_where_it_looked_when_no_target_answers() -> None:
    backend = UdpBackend(('127.0.0.1', 9), open_timeout_s=0.5)
    with pytest.raises(RigError, match=r'no answer from a rig target at udp://127\.0\.0\.1:9 within 0\.5 s'):
        backend.open(LinkSetup('realtime', 0.001, 0.05, 5.0))
    backend.close()


class FakeTarget:
    """A target in a thread that answers the HELLO with ``welcome(hello)``, then sends samples as ``serve``
    says, and records every datagram the bridge sends (decoded) until it sends BYE or ``serve`` ends."""

    def __init__(self, welcome: Any, serve: Any = None) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(('127.0.0.1', 0))
        self.sock.settimeout(0.05)
        self.address = self.sock.getsockname()
        self.got: list[p.Datagram] = []
        self.welcome, self.serve = welcome, serve
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def receive(self, until: float) -> p.Datagram | None:
        while time.monotonic() < until:
            try:
                data, self.peer = self.sock.recvfrom(2048)
            except TimeoutError:
                continue
            self.got.append(p.decode(data, p.TO_TARGET)[1])
            return self.got[-1]
        return None

    def send(self, datagram: p.Datagram, version: int | None = None, sequence: int = 0) -> None:
        data = p.encode(datagram, sequence)
        if version is not None:
            body = data[:4] + struct.pack('<H', version) + data[6:-4]
            data = body + struct.pack('<I', zlib.crc32(body))
        self.sock.sendto(data, self.peer)

    def _run(self) -> None:
        hello = self.receive(time.monotonic() + 5.0)
        assert isinstance(hello, p.Hello)
        self.send(self.welcome(hello))
        if self.serve is not None:
            self.serve(self, hello)
        end = time.monotonic() + 5.0
        while not any(isinstance(d, p.Bye) for d in self.got[-3:]) and self.receive(end) is not None:
            pass
        while self.receive(time.monotonic() + 0.1) is not None:  # the later BYE copies
            pass

    def close(self) -> None:
        self.thread.join(timeout=10)
        self.sock.close()


def _welcome(**changes: Any) -> Any:
    def welcome(hello: p.Hello) -> p.Welcome:
        fields = {'session': hello.session, 'period_ns': hello.period_ns, 'watchdog_ms': hello.watchdog_ms,
                  'periods': 600, 'min_voltage_v': 0.0, 'max_voltage_v': 10.0, 'max_pressure_pa': 0.0,
                  'identity': 'fake', **changes}
        return p.Welcome(**fields)
    return welcome


@pytest.mark.parametrize(('changes', 'sentence'), [
    ({'period_ns': 2_000_000}, 'samples every 2000000 ns, the bridge asked for 1000000 ns'),
    ({'watchdog_ms': 100}, 'would apply a watchdog of 100 ms, the bridge asked for 50 ms'),
    ({'min_voltage_v': 5.5}, r'allows valve voltages 5\.5\.\.10 V, which leave out the safe voltage 5 V'),
])
def test_bridge_refuses_a_welcome_that_breaks_the_handshake_and_ends_the_targets_session(
        changes: dict[str, Any], sentence: str) -> None:
    """H4: a 2 ms target answering a 1 ms HELLO (or another watchdog, a range without the safe voltage) is
    refused in one sentence naming both values, and the session the target opened is ended with BYE 1."""
    fake = FakeTarget(_welcome(**changes))
    backend = UdpBackend(fake.address, open_timeout_s=2.0)
    with pytest.raises(RigError, match=sentence):
        backend.open(LinkSetup('realtime', 0.001, 0.05, 5.0))
    backend.close()
    fake.close()
    byes = [d for d in fake.got if isinstance(d, p.Bye)]
    assert len(byes) == 3 and all(b.reason == p.ByeReason.STOPPED and b.session == fake.got[0].session for b in byes)
    assert not any(isinstance(d, p.Command) for d in fake.got)


def _drive(backend: UdpBackend, until_s: float, answer: bool = True) -> list[int]:
    """The node's loop in brief: wait on the socket, take each sample, answer it (both valves 5.5 V)."""
    taken: list[int] = []
    while time.monotonic() < until_s and backend.failure is None and not backend.finished:
        backend.wait(time.monotonic() + 0.05)
        while (reading := backend.read()) is not None:
            taken.append(reading.index)
            if answer:
                backend.write(reading.index, 5.5, 5.5)
    return taken


def test_bridge_stops_on_a_datagram_of_another_version_in_the_session() -> None:
    """B9 and F4: a target restarted with other firmware answers in its own version; the bridge stops at once
    with one sentence naming both versions (it never answers with a REFUSE of its own)."""
    def serve(fake: FakeTarget, hello: p.Hello) -> None:
        while not isinstance(fake.receive(time.monotonic() + 5.0), p.Start):
            pass
        fake.send(p.Sample(hello.session, 0, 0, 2e5, 3e5, 5.5e5, 0.0, 0.0, 0, -1, 5.0, 5.0))
        fake.receive(time.monotonic() + 1.0)
        fake.send(p.Refuse(0, p.Refusal.VERSION, 3, 'this target speaks version 3'), version=3)

    fake = FakeTarget(_welcome(), serve)
    backend = UdpBackend(fake.address, silence_timeout_s=2.0)
    backend.open(LinkSetup('realtime', 0.001, 0.05, 5.0))
    backend.start()
    started = time.monotonic()
    _drive(backend, started + 5.0)
    assert backend.failure is not None and time.monotonic() - started < 1.5
    assert 'speaks rig protocol version 3, this bridge speaks version 2' in backend.failure
    backend.close()
    fake.close()
    assert {type(d) for d in fake.got} <= {p.Hello, p.Start, p.Command, p.Bye}


def test_after_a_silent_target_the_bridge_sends_bye_and_no_command_a_target_would_drop() -> None:
    """B4, B9: the bridge sends one COMMAND per sample, in rising order; while the target is silent it probes
    with START (not its last command again), and after giving up it sends BYE, not a command answering a
    sample it has answered (which the target would drop as stale, C3); the sentence says what keeps the
    valves safe."""
    def serve(fake: FakeTarget, hello: p.Hello) -> None:
        while not isinstance(fake.receive(time.monotonic() + 5.0), p.Start):
            pass
        for k in range(100):  # then silence: the target's power is cut, it hears on
            fake.send(p.Sample(hello.session, k, k * 1_000_000, 2e5, 3e5, 5.5e5, 0.0, 0.0, 0, k - 1, 5.5, 5.5))
            while not isinstance(got := fake.receive(time.monotonic() + 1.0), p.Command) or got.answers != k:
                assert got is not None

    fake = FakeTarget(_welcome(), serve)
    backend = UdpBackend(fake.address, silence_timeout_s=0.5)
    backend.open(LinkSetup('realtime', 0.001, 0.05, 5.0))
    backend.start()
    taken = _drive(backend, time.monotonic() + 10.0)
    assert taken == list(range(100)) and backend.failure is not None
    assert 'has been silent for' in backend.failure and 'watchdog' in backend.failure
    backend.write(99, 5.0, 5.0, safe=True)  # what a bridge that "commands the safe state" now would send
    backend.close()
    fake.close()
    answers = [d.answers for d in fake.got if isinstance(d, p.Command)]
    assert answers == list(range(100))
    after = fake.got[max(i for i, d in enumerate(fake.got) if isinstance(d, p.Command)) + 1:]
    assert sum(isinstance(d, p.Start) for d in after) >= 2  # the probes while silent (every 0.2 s)
    assert [type(d) for d in after[-3:]] == [p.Bye] * 3


def test_the_bridge_answers_again_a_targets_re_send_and_not_a_copy_the_link_made() -> None:
    """B3: sample 0 heard again with a new sequence number is the target's re-send (R1): the bridge's answer was
    lost, and it sends it again; a copy with a sequence number heard is the link's duplicate, which the target
    never sent twice: answering it again would only reach the target as a stale command (C3, N7)."""
    def serve(fake: FakeTarget, hello: p.Hello) -> None:
        while not isinstance(fake.receive(time.monotonic() + 5.0), p.Start):
            pass
        sample = p.Sample(hello.session, 0, 0, 2e5, 3e5, 5.5e5, 0.0, 0.0, 0, -1, 5.0, 5.0)
        fake.send(sample, sequence=7)
        while not isinstance(fake.receive(time.monotonic() + 1.0), p.Command):
            pass
        fake.send(sample, sequence=7)  # the link's duplicate
        time.sleep(0.2)
        fake.send(sample, sequence=8)  # the target's re-send, 50 ms after the one before
        time.sleep(0.2)
        fake.send(sample, sequence=8)  # the link's copy of it
        time.sleep(0.2)
        fake.send(p.Bye(hello.session, p.ByeReason.FINISHED))

    fake = FakeTarget(_welcome(), serve)
    backend = UdpBackend(fake.address, silence_timeout_s=2.0)
    backend.open(LinkSetup('realtime', 0.001, 0.05, 5.0))
    backend.start()
    _drive(backend, time.monotonic() + 3.0)
    resends = backend.link.command_resends
    backend.close()
    fake.close()
    commands = [d for d in fake.got if isinstance(d, p.Command)]
    assert [c.answers for c in commands] == [0, 0] and commands[0] == commands[1]
    assert resends == 1 and backend.link.stale_samples == 3


def test_a_configured_bridge_keeps_its_session_past_the_targets_session_timeout(tmp_path: Path) -> None:
    """B2, S6: configured and not yet activated, the bridge repeats HELLO every second, so a target whose
    session timeout is 2 s still has the session when START comes 3 s later."""
    with _target(tmp_path, 'realtime', watchdog_ms=20, session_timeout_s=2.0) as (address, stats):
        backend = UdpBackend(address)
        backend.open(LinkSetup('realtime', 0.001, 0.02, 5.0))
        _drive(backend, time.monotonic() + 3.0)
        assert backend.failure is None
        backend.start()
        taken = _drive(backend, time.monotonic() + 0.3)  # the 600-period session half run
        backend.close()
    assert taken and taken[0] == 0 and stats['end'] == 'stopped' and stats['commands_applied'] >= 1


def test_the_bridges_end_collects_the_stats_of_a_target_that_runs_until_bye(tmp_path: Path) -> None:
    """B8, R6, X3: a target whose WELCOME says 0 periods runs until the bridge's BYE; the bridge's end takes the
    target's STATS into its link statistics (B10) before it is finished."""
    with _target(tmp_path, 'lockstep', until_bye=True) as (address, stats):
        backend = UdpBackend(address)
        info = backend.open(LinkSetup('lockstep', 0.001, 0.02, 5.0))
        assert info.periods == 0
        backend.start()
        taken: list[int] = []
        while len(taken) < 1000:  # past the scenario's 600 periods
            taken += _drive(backend, time.monotonic() + 0.01)
        backend.end()
        _drive(backend, time.monotonic() + 1.0, answer=False)
        assert backend.finished
        backend.close()
    target = backend.link.extra['target']
    assert stats['end'] == 'stopped' and target['periods'] == stats['periods'] >= 1000
    assert target['commands_applied'] == stats['commands_applied'] == backend.link.commands_sent

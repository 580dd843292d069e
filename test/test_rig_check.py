"""``pneumatic-arc rig-check`` against rig targets: every check passes for the reference target (real time and
lockstep, in under 60 s), and against targets that break one rule each, the check of that rule fails."""

from __future__ import annotations

import dataclasses
import json
import multiprocessing
import socket
import subprocess
import sys
import time
import zlib
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest
from rig_targets import RigTarget
from test_rig_protocol import SHORT

from pneumatic_arc.experiment import scenario
from pneumatic_arc.rig.check import CheckOptions, Report, Status, run_checks
from pneumatic_arc.rig.check.catalogue import CHECKS, LOCKSTEP, REALTIME
from pneumatic_arc.rig.link import protocol as p
from pneumatic_arc.rig.target import ReferenceTarget, TargetConfig, TargetRules
from pneumatic_arc.rig.target.rules import MAX_VOLTAGE_V, MIN_VOLTAGE_V

pytestmark = pytest.mark.serial
"""Every test here times a session or the link against the wall clock: `make test` runs them alone."""

CLI = [sys.executable, '-m', 'pneumatic_arc.cli', 'rig-check']


def _scenario(tmp_path: Path, duration_s: float) -> Path:
    path = tmp_path / 'short.yaml'
    path.write_text(SHORT.replace('duration: 0.6', f'duration: {duration_s}'))
    return path


def _statuses(report: Report) -> dict[str, str]:
    return {r.name: r.status.value for r in report.ordered()}


# --- the reference target passes ---------------------------------------------------------------------

@pytest.mark.slow
def test_rig_check_passes_a_real_time_target_that_can_restart_in_under_a_minute(tmp_path: Path,
                                                                              rig_target: RigTarget) -> None:
    """Every check, the optional ones too (the restart, the session timeout): PASS, within 60 s."""
    path = _scenario(tmp_path, 6.0)
    extra = ('--sessions', '0', '--session-timeout-s', '2')
    with rig_target.start(path, mode='realtime', extra=extra) as (proc, address):
        current = [proc]

        def restart() -> None:
            current[0].kill()
            current[0].wait(timeout=10)
            listen = f'{address[0]}:{address[1]}'
            again = subprocess.Popen(rig_target.command(path, mode='realtime', listen=listen, extra=extra),
                                     stdout=subprocess.PIPE, text=True)
            current[0] = again
            assert again.stdout is not None and 'listening on' in again.stdout.readline()

        started = time.monotonic()
        try:
            report = run_checks(CheckOptions(address, timing_s=3.0, valve_range=(4.5, 5.5), session_timeout_s=4.0,
                                             restart=restart), progress=print)
        finally:
            current[0].kill()
            current[0].wait(timeout=10)
        took = time.monotonic() - started
    print(report.summary(), f'in {took:.1f} s')
    statuses = _statuses(report)
    assert report.mode == 'realtime'
    assert statuses == {c.name: 'SKIP' if c.modes == LOCKSTEP else 'PASS' for c in CHECKS}, [
        r.line() for r in report.ordered() if r.status != Status.PASS]
    assert report.exit_status == 0 and took < 60.0


@pytest.mark.slow
def test_rig_check_on_the_command_line_passes_a_lockstep_target_and_says_so_in_json(tmp_path: Path,
                                                                                 rig_target: RigTarget) -> None:
    path = _scenario(tmp_path, 2.0)
    with rig_target.start(path, mode='lockstep', extra=('--sessions', '0')) as (_, address):
        started = time.monotonic()
        done = subprocess.run([*CLI, f'udp://{address[0]}:{address[1]}', '--json'], capture_output=True, text=True,
                              timeout=120)
        took = time.monotonic() - started
    assert done.returncode == 0, done.stdout + done.stderr
    report = json.loads(done.stdout)
    assert report['mode'] == 'lockstep' and report['fail'] == 0 and took < 60.0
    by_name = {c['name']: c for c in report['checks']}
    assert all(by_name[c.name]['status'] == ('SKIP' if c.modes == REALTIME or not c.mandatory else 'PASS')
               for c in CHECKS), [c for c in report['checks'] if c['status'] == 'FAIL']
    assert by_name['R6 end']['figure'] == 'samples 0..1999, BYE 0'
    assert 'PASS  L3 re-send' in done.stderr  # the progress, check by check


def test_rig_check_refuses_what_it_cannot_use_in_one_sentence() -> None:
    for args, says in (([], "give the target's address"),
                       (['udp://256.1.1.1:5800'], '256.1.1.1 is not an IPv4 address'),
                       (['udp://127.0.0.1:9', '--valve-range', '6:5'], "--valve-range '6:5' is not LO:HI"),
                       (['udp://127.0.0.1:9', '--valve-range', '4:11'], "--valve-range '4:11' is not LO:HI"),
                       (['udp://127.0.0.1:9', '--watchdog-ms', '0'], '--watchdog-ms 0 must be within 1..1000 ms'),
                       (['udp://127.0.0.1:9', '--session-timeout-s', '1'], 'below the 2 s a target may take')):
        done = subprocess.run([*CLI, *args], capture_output=True, text=True, timeout=60)
        assert done.returncode == 2 and 'Traceback' not in done.stderr, (args, done.stderr)
        assert says in done.stderr and done.stderr.count('\n') == 1, (args, done.stderr)


def test_rig_check_says_which_checks_are_mandatory_and_what_the_others_need() -> None:
    shown = subprocess.run([*CLI, '--help'], capture_output=True, text=True, timeout=60, check=True).stdout
    for needs in ('--valve-range LO:HI', '--restart-command CMD', '--session-timeout-s S'):
        assert needs in shown
    assert 'Mandatory checks' in shown and 'docs/rig_check.md' in shown


def test_a_silent_address_fails_and_exits_1() -> None:
    free = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    free.bind(('127.0.0.1', 0))
    port = free.getsockname()[1]
    free.close()  # nothing listens there now
    report = run_checks(CheckOptions(('127.0.0.1', port)))
    assert report.results['H1 handshake'].status == Status.FAIL
    assert 'is the target listening there?' in report.results['E datagrams'].detail
    assert report.exit_status == 1


# --- targets that break one rule each ---------------------------------------------------------------

class CrcIgnored(TargetRules):
    """F3: takes a datagram whatever its CRC-32."""

    def decode(self, data: bytes) -> p.Datagram:
        if len(data) >= 16:
            data = data[:-4] + p.CRC.pack(zlib.crc32(data[:-4]))
        return super().decode(data)


class OtherPeriod(TargetRules):
    """H3: a WELCOME of another period than the HELLO's (it samples at 2 ms, whatever it was asked)."""

    def welcome_for(self, hello: p.Hello) -> p.Welcome:
        return dataclasses.replace(super().welcome_for(hello), period_ns=2 * self.period_ns)


class BusyWelcomed(TargetRules):
    """S2: a HELLO of another session while one is open gets the open session's WELCOME, not REFUSE 4."""

    def _hello(self, hello: p.Hello, addr: Any, now: float) -> None:
        if self.peer is not None and self.welcome is not None:
            self.send(self.welcome, addr)
        else:
            super()._hello(hello, addr, now)


class ClosedAnswered(TargetRules):
    """S3: forgets the session it closed last: its late datagrams get REFUSE 5."""

    def handle(self, datagram: p.Datagram, addr: Any, now: float) -> str | None:
        self.last_closed = 0
        return super().handle(datagram, addr, now)


class SessionZeroWelcomed(TargetRules):
    """S1 broken: a HELLO of session 0 opens a session 0."""

    def handle(self, datagram: p.Datagram, addr: Any, now: float) -> str | None:
        if datagram.session == 0 and isinstance(datagram, p.Hello):
            self._hello(datagram, addr, now)
            return None
        return super().handle(datagram, addr, now)


class StaleApplied(TargetRules):
    """C3: takes a command answering an older sample than the newest valid one (and a duplicate)."""

    def valid(self, c: p.Command) -> bool:
        return c.answers <= self.newest_sent and all(MIN_VOLTAGE_V <= v <= MAX_VOLTAGE_V
                                                      for v in (c.valve_a_v, c.valve_b_v))


class NanTaken(TargetRules):
    """C4: the range check written as 'below or above', which a NaN passes."""

    def valid(self, c: p.Command) -> bool:
        return c.answers <= self.newest_sent and c.answers > self.held[0] and not any(
            v < MIN_VOLTAGE_V or v > MAX_VOLTAGE_V for v in (c.valve_a_v, c.valve_b_v))


class NoWatchdog(TargetRules):
    """W1: a watchdog that never trips."""

    def watchdog(self, now: float) -> bool:
        return False


class OneCopy(TargetRules):
    """X3: STATS and BYE once, not three times."""

    copies = 1


class BadNotCounted(TargetRules):
    """N6: drops the datagrams that fail F1-F9 without counting them."""

    def _bad(self) -> None:
        pass


class NoResend(ReferenceTarget):
    """R1, L3: an unanswered sample is never sent again."""

    resend_s = 3600.0


def _serve(rules: type[TargetRules], target: type[ReferenceTarget], path: Path, mode: str, conn: Any) -> None:
    """In the child process: the broken target on a port of its own, serving sessions until it is stopped."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(('127.0.0.1', 0))
    broken = type('Broken', (target,), {'Rules': rules})
    server = broken(scenario.load(path), sock, TargetConfig(mode=mode, sessions=0, until_bye=True,
                                                             session_timeout_s=2.0))
    conn.send(sock.getsockname())
    server.serve_sessions()


@contextmanager
def broken_target(tmp_path: Path, rules: type[TargetRules], target: type[ReferenceTarget],
                  mode: str) -> Iterator[tuple[str, int]]:
    """A reference target with one rule broken, in a process of its own (no interpreter shared with the checker)."""
    context = multiprocessing.get_context('spawn')
    parent, child = context.Pipe()
    proc = context.Process(target=_serve, args=(rules, target, _scenario(tmp_path, 30.0), mode, child), daemon=True)
    proc.start()
    try:
        assert parent.poll(60), 'the broken target did not start'
        yield parent.recv()
    finally:
        proc.terminate()
        proc.join(timeout=10)
        if proc.is_alive():
            proc.kill()
            proc.join(timeout=10)


@pytest.mark.parametrize(('rules', 'target', 'mode', 'fails'), [
    (CrcIgnored, ReferenceTarget, 'realtime', {'F3 checksum', 'F3 bit flips'}),
    (OtherPeriod, ReferenceTarget, 'realtime', {'H3 welcome'}),
    (BusyWelcomed, ReferenceTarget, 'realtime', {'S2 busy'}),
    (ClosedAnswered, ReferenceTarget, 'realtime', {'S3 closed session'}),
    (TargetRules, NoResend, 'realtime', {'R1 sample 0'}),
    (TargetRules, NoResend, 'lockstep', {'R1 sample 0', 'L3 re-send'}),
    (StaleApplied, ReferenceTarget, 'realtime', {'C3 older'}),
    (NanTaken, ReferenceTarget, 'realtime', {'C4 out of range'}),
    (NoWatchdog, ReferenceTarget, 'realtime', {'W1 watchdog'}),
    (OneCopy, ReferenceTarget, 'lockstep', {'X3 closing'}),
    (BadNotCounted, ReferenceTarget, 'lockstep', {'N counts'}),
    (SessionZeroWelcomed, ReferenceTarget, 'lockstep', {'S1 session 0'}),
], ids=['F3', 'H3', 'S2', 'S3', 'R1', 'L3', 'C3', 'C4', 'W1', 'X3', 'N6', 'S1'])
def test_a_target_that_breaks_a_rule_fails_its_check(tmp_path: Path, rules: type[TargetRules],
                                                     target: type[ReferenceTarget], mode: str, fails: set[str]) -> None:
    with broken_target(tmp_path, rules, target, mode) as address:
        report = run_checks(CheckOptions(address, timing_s=0.5))
    failed = {r.name for r in report.ordered() if r.status == Status.FAIL}
    print('\n'.join(report.results[name].line() for name in sorted(failed)))
    assert fails <= failed and report.exit_status == 1
    if rules is OtherPeriod:
        assert 'period 2000000 ns, the HELLO asked for 1000000 ns' in report.results['H3 welcome'].detail
    if rules is NoWatchdog:
        assert "shows the watchdog's safe state" in report.results['W1 watchdog'].detail
    if rules is BadNotCounted:
        assert 'bad_datagrams 0, the run shows 17' in report.results['N counts'].detail

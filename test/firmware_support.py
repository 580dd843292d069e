"""The C reference target (firmware/) from Python: its core through ctypes on build/firmware/libparc.so
(the codec, and the session machine behind a clock the test sets), and parc-target as a process.

The structs below mirror firmware/core/parc_wire.h field for field; ``test_the_ctypes_mirror_has_the_c_size``
holds them to the compiler's layout."""

from __future__ import annotations

import contextlib
import ctypes
import math
import shutil
import subprocess
from collections.abc import Iterator
from ctypes import c_double, c_int, c_int32, c_uint8, c_uint16, c_uint32, c_uint64
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[1]
BUILD = ROOT / 'build' / 'firmware'
TARGET = BUILD / 'parc-target'
BARE_LOOP = BUILD / 'bare-loop'

# parc_wire.h: types, sides, checks
HELLO, WELCOME, REFUSE, START, SAMPLE, COMMAND, BYE, STATS = range(1, 9)
ANY_SIDE, TARGET_SIDE, BRIDGE_SIDE = 0, 1, 2
SERVES_REALTIME, SERVES_LOCKSTEP = 1, 2
STATUS_SAFE, STATUS_VENTING, STATUS_OVERRUN, STATUS_WATCHDOG = 1, 4, 16, 32
IDLE, OPEN, WAITING, RUNNING, ENDING = range(5)
BRIDGE = (0x7F000001, 40000)   # the address the harness's datagrams come from


class Hello(ctypes.Structure):
    _fields_ = [('mode', c_uint8), ('period_ns', c_uint32), ('watchdog_ms', c_uint32),
                ('safe_voltage_a_v', c_double), ('safe_voltage_b_v', c_double)]


class Welcome(ctypes.Structure):
    _fields_ = [('period_ns', c_uint32), ('watchdog_ms', c_uint32), ('periods', c_uint32),
                ('min_voltage_v', c_double), ('max_voltage_v', c_double), ('max_pressure_pa', c_double),
                ('identity', c_uint8 * 32)]


class Refuse(ctypes.Structure):
    _fields_ = [('reason', c_uint8), ('target_version', c_uint16), ('text', c_uint8 * 64)]


class Sample(ctypes.Structure):
    _fields_ = [('index', c_uint32), ('target_time_ns', c_uint64), ('pressure_a_pa', c_double),
                ('pressure_b_pa', c_double), ('supply_pressure_pa', c_double), ('position_m', c_double),
                ('velocity_m_per_s', c_double), ('status', c_uint32), ('applied_index', c_int32),
                ('applied_valve_a_v', c_double), ('applied_valve_b_v', c_double)]


class Command(ctypes.Structure):
    _fields_ = [('answers', c_uint32), ('valve_a_v', c_double), ('valve_b_v', c_double), ('flags', c_uint8)]


class Bye(ctypes.Structure):
    _fields_ = [('reason', c_uint8)]


STATS_FIELDS = ('periods', 'commands_applied', 'missed_periods', 'safe_state_periods', 'watchdog_trips',
                'bad_datagrams', 'stale_commands', 'overruns', 'latency_p50_us', 'latency_p99_us')


class Stats(ctypes.Structure):
    _fields_ = [(name, c_uint32) for name in STATS_FIELDS]


class Payload(ctypes.Union):
    _fields_ = [('hello', Hello), ('welcome', Welcome), ('refuse', Refuse), ('sample', Sample),
                ('command', Command), ('bye', Bye), ('stats', Stats)]


class Msg(ctypes.Structure):
    _fields_ = [('version', c_uint16), ('type', c_uint8), ('flags', c_uint8), ('sequence', c_uint32),
                ('session', c_uint32), ('u', Payload)]

    def payload(self) -> Any:
        name = {HELLO: 'hello', WELCOME: 'welcome', REFUSE: 'refuse', SAMPLE: 'sample', COMMAND: 'command',
                BYE: 'bye', STATS: 'stats'}.get(self.type)
        return getattr(self.u, name) if name else None


def text_of(field: Any) -> str:
    """E5: a fixed text field up to its first NUL."""
    return bytes(field).split(b'\0', 1)[0].decode('utf-8', errors='replace')


def build() -> ctypes.CDLL:
    """``make firmware`` (seconds; nothing when it is up to date) and the shared core, loaded."""
    if shutil.which('cc') is None:
        pytest.skip('no C compiler (cc) on this machine')
    done = subprocess.run(['make', '-s', 'firmware'], cwd=ROOT, capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr
    lib = ctypes.CDLL(str(BUILD / 'libparc.so'))
    lib.parc_crc32.restype = c_uint32
    lib.parc_crc32.argtypes = [ctypes.c_char_p, ctypes.c_size_t]
    lib.parc_decode.restype = c_int
    lib.parc_decode.argtypes = [ctypes.c_char_p, ctypes.c_size_t, c_int, ctypes.POINTER(Msg)]
    lib.parc_encode.restype = ctypes.c_size_t
    lib.parc_encode.argtypes = [ctypes.POINTER(Msg), ctypes.c_char_p, ctypes.c_size_t]
    lib.harness_init.restype = c_int
    lib.harness_init.argtypes = [c_uint32, c_uint8, c_uint32, c_uint32, c_double, c_uint64]
    lib.harness_set_time.argtypes = [c_uint64]
    lib.harness_receive.argtypes = [ctypes.c_char_p, c_uint32, c_uint32, c_uint16]
    lib.harness_poll.restype = c_uint64
    lib.harness_poll.argtypes = [ctypes.POINTER(ctypes.c_int64)]
    lib.harness_take.restype = c_uint32
    lib.harness_take.argtypes = [ctypes.c_char_p, c_uint32, ctypes.POINTER(c_uint32), ctypes.POINTER(c_uint16)]
    lib.harness_state.restype = c_int
    lib.harness_valves.argtypes = [ctypes.POINTER(c_double), ctypes.POINTER(c_double), ctypes.POINTER(c_int)]
    lib.harness_set_pressures.argtypes = [c_double, c_double]
    lib.harness_msg_size.restype = c_uint32
    return lib


def decode(lib: ctypes.CDLL, data: bytes, side: int = ANY_SIDE) -> tuple[int, Msg]:
    """The C decoder's verdict (0 or the number of the F rule that failed) and what it read."""
    msg = Msg()
    return lib.parc_decode(data, len(data), side, ctypes.byref(msg)), msg


def encode(lib: ctypes.CDLL, msg: Msg) -> bytes:
    buf = ctypes.create_string_buffer(128)
    n = lib.parc_encode(ctypes.byref(msg), buf, len(buf))
    assert n > 0
    return buf.raw[:n]


def message(kind: int, session: int, sequence: int = 0, **fields: float) -> Msg:
    """A datagram of ``kind`` with these payload fields (the encoder fills the header)."""
    msg = Msg(type=kind, session=session, sequence=sequence)
    payload = msg.payload()
    for name, value in fields.items():
        setattr(payload, name, value)
    return msg


@dataclass
class Sent:
    msg: Msg
    to: tuple[int, int]
    at_ns: int


class Harness:
    """One target of libparc.so (the core with the in-memory rig) on a clock this test sets."""

    def __init__(self, lib: ctypes.CDLL, *, period_ns: int = 1_000_000, modes: int = SERVES_REALTIME,
                 watchdog_limit_ms: int = 50, periods: int = 0, max_pressure_pa: float = 0.0,
                 start_ns: int = 1_000_000_000) -> None:
        self.lib = lib
        self.now_ns = start_ns
        self.sent: list[Sent] = []
        self.tick_lateness_ns: list[int] = []
        self._sequence = 0
        assert lib.harness_init(period_ns, modes, watchdog_limit_ms, periods, max_pressure_pa, start_ns) == 0

    @property
    def state(self) -> int:
        return int(self.lib.harness_state())

    def send(self, kind: int, session: int, *, raw: bytes | None = None, sender: tuple[int, int] = BRIDGE,
             **fields: float) -> list[Sent]:
        """One datagram to the target at the current time; returns what it answered."""
        data = raw if raw is not None else encode(self.lib, message(kind, session, self._sequence, **fields))
        self._sequence += 1
        self.lib.harness_receive(data, len(data), *sender)
        return self._collect()

    def run_until(self, t_ns: int) -> list[Sent]:
        """The target's timed work at each deadline it asks for, up to ``t_ns``; what it sent meanwhile."""
        out = self._collect()
        late = ctypes.c_int64()
        while True:
            deadline = int(self.lib.harness_poll(ctypes.byref(late)))
            if late.value >= 0:
                self.tick_lateness_ns.append(late.value)
            out += self._collect()
            if deadline > t_ns:
                break
            self.now_ns = max(self.now_ns, deadline)
            self.lib.harness_set_time(self.now_ns)
        self.now_ns = t_ns
        self.lib.harness_set_time(t_ns)
        return out

    def at(self, t_ns: int) -> None:
        """Set the clock without polling (a late poll: the target overslept)."""
        self.now_ns = t_ns
        self.lib.harness_set_time(t_ns)

    def valves(self) -> tuple[float, float, bool]:
        a, b, safe = c_double(), c_double(), c_int()
        self.lib.harness_valves(ctypes.byref(a), ctypes.byref(b), ctypes.byref(safe))
        return a.value, b.value, bool(safe.value)

    def _collect(self) -> list[Sent]:
        out = []
        buf = ctypes.create_string_buffer(128)
        host, port = c_uint32(), c_uint16()
        while n := self.lib.harness_take(buf, len(buf), ctypes.byref(host), ctypes.byref(port)):
            check, msg = decode(self.lib, buf.raw[:n], BRIDGE_SIDE)
            assert check == 0, f'the target sent a datagram its own decoder rejects by F{check}'
            out.append(Sent(msg, (host.value, port.value), self.now_ns))
        self.sent += out
        return out


def of_type(sent: list[Sent], kind: int) -> list[Msg]:
    return [s.msg for s in sent if s.msg.type == kind]


def isnan(x: float) -> bool:
    return math.isnan(x)


@contextlib.contextmanager
def target_process(*args: str) -> Iterator[tuple[subprocess.Popen[str], tuple[str, int]]]:
    """parc-target on a free port of 127.0.0.1 with ``args``; yields it and its address once it listens,
    and stops it on the way out."""
    build()
    proc = subprocess.Popen([str(TARGET), '--listen', '127.0.0.1:0', *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        assert 'listening on udp://' in line, line + (proc.stderr.read() if proc.stderr else '')
        host, port = line.split('udp://', 1)[1].split()[0].rsplit(':', 1)
        yield proc, (host, int(port))
    finally:
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=5)

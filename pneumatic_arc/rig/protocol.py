"""The rig link's datagrams (protocol version 1): fixed sizes, little-endian, CRC-32 at the end.

Every datagram is a 12-byte header, a payload whose size the type fixes, and a 4-byte CRC-32
(``zlib.crc32``, the IEEE 802.3 polynomial) of everything before it:

======  ====  =======================================================================
offset  type  header field
======  ====  =======================================================================
0       4s    magic ``b'PARC'``
4       u16   protocol version (:data:`VERSION`)
6       u8    datagram type (:class:`Kind`)
7       u8    flags (0; reserved)
8       u32   sequence number of the sender, +1 per datagram sent
======  ====  =======================================================================

docs/rig_protocol.md has the byte table of every payload and the session's sequence; this module
is that table in code (one ``struct.Struct`` per type). :func:`decode` never raises anything but
:class:`ProtocolError`, whatever bytes it is given.
"""

from __future__ import annotations

import dataclasses
import enum
import struct
import zlib
from dataclasses import dataclass
from typing import Any, ClassVar

MAGIC = b'PARC'
VERSION = 1
HEADER = struct.Struct('<4sHBBI')
CRC = struct.Struct('<I')
IDENTITY_BYTES = 32
MAX_PERIODS = 2**32 - 1
"""The most periods a session can count: WELCOME's periods and a sample's index are u32."""
TEXT_BYTES = 64


class ProtocolError(ValueError):
    """A datagram that is not a valid datagram of this protocol (the message says what is wrong)."""


class Kind(enum.IntEnum):
    """Datagram types."""

    HELLO = 1
    WELCOME = 2
    REFUSE = 3
    START = 4
    SAMPLE = 5
    COMMAND = 6
    BYE = 7
    STATS = 8


class Mode(enum.IntEnum):
    """How the target keeps time: on its own clock, or one period per command (simulators only)."""

    REALTIME = 0
    LOCKSTEP = 1


class Refusal(enum.IntEnum):
    """Why a target refused a HELLO (or a datagram of a session it does not know)."""

    VERSION = 1
    PERIOD = 2
    MODE = 3
    BUSY = 4
    NO_SESSION = 5
    WATCHDOG = 6


class ByeReason(enum.IntEnum):
    """Why a session ends."""

    FINISHED = 0
    STOPPED = 1
    ERROR = 2


# status bits of a sample (the same values as pneumatic_arc_msgs/RigSample's STATUS_*)
STATUS_SAFE_STATE = 1
STATUS_INTERLOCK = 2
STATUS_VENTING = 4
STATUS_SENSOR_FAULT = 8
STATUS_OVERRUN = 16
STATUS_WATCHDOG = 32
COMMAND_SAFE_STATE = 1
"""COMMAND flag: put both valves in the safe state (the voltages are then the safe voltages)."""


@dataclass(frozen=True)
class Hello:
    """Bridge to target: open a session with this period, watchdog and safe state."""

    session: int
    mode: Mode
    period_ns: int
    watchdog_ms: int
    safe_voltage_a_v: float
    safe_voltage_b_v: float
    KIND: ClassVar[Kind] = Kind.HELLO
    LAYOUT: ClassVar[struct.Struct] = struct.Struct('<IB3xIIdd')


@dataclass(frozen=True)
class Welcome:
    """Target to bridge: the session is open; who the target is and what it allows."""

    session: int
    period_ns: int
    watchdog_ms: int
    periods: int
    """Periods the target will run (0: until the bridge says BYE)."""
    min_voltage_v: float
    max_voltage_v: float
    max_pressure_pa: float
    """The target's own hard limit on any chamber [Pa abs], 0: none; above it the target vents by itself."""
    identity: str
    KIND: ClassVar[Kind] = Kind.WELCOME
    LAYOUT: ClassVar[struct.Struct] = struct.Struct(f'<IIIIddd{IDENTITY_BYTES}s')


@dataclass(frozen=True)
class Refuse:
    """Target to bridge: no session, and why (with the target's protocol version)."""

    reason: Refusal
    target_version: int
    text: str
    KIND: ClassVar[Kind] = Kind.REFUSE
    LAYOUT: ClassVar[struct.Struct] = struct.Struct(f'<BxH{TEXT_BYTES}s')


@dataclass(frozen=True)
class Start:
    """Bridge to target: start sampling (the bridge is active)."""

    session: int
    KIND: ClassVar[Kind] = Kind.START
    LAYOUT: ClassVar[struct.Struct] = struct.Struct('<I')


@dataclass(frozen=True)
class Sample:
    """Target to bridge: every sensor at sample ``index``, and the command the target applied."""

    session: int
    index: int
    target_time_ns: int
    pressure_a_pa: float
    pressure_b_pa: float
    supply_pressure_pa: float
    position_m: float
    velocity_m_per_s: float
    status: int
    applied_index: int
    """The sample the applied command answered; -1 when the valves are in the safe state."""
    applied_valve_a_v: float
    applied_valve_b_v: float
    KIND: ClassVar[Kind] = Kind.SAMPLE
    LAYOUT: ClassVar[struct.Struct] = struct.Struct('<IIQdddddIidd')


@dataclass(frozen=True)
class Command:
    """Bridge to target: both valve voltages, answering sample ``answers``."""

    session: int
    answers: int
    valve_a_v: float
    valve_b_v: float
    flags: int
    KIND: ClassVar[Kind] = Kind.COMMAND
    LAYOUT: ClassVar[struct.Struct] = struct.Struct('<IIddB3x')


@dataclass(frozen=True)
class Bye:
    """Either side: the session ends."""

    session: int
    reason: ByeReason
    KIND: ClassVar[Kind] = Kind.BYE
    LAYOUT: ClassVar[struct.Struct] = struct.Struct('<IB3x')


@dataclass(frozen=True)
class Stats:
    """Target to bridge, before its BYE: the session as the target saw it."""

    session: int
    periods: int
    commands_applied: int
    missed_periods: int
    """Periods at whose start no new valid command had come."""
    safe_state_periods: int
    watchdog_trips: int
    bad_datagrams: int
    stale_commands: int
    overruns: int
    latency_p50_us: int
    """Sample sent to the first valid command answering it, median [µs]; 0: none."""
    latency_p99_us: int
    KIND: ClassVar[Kind] = Kind.STATS
    LAYOUT: ClassVar[struct.Struct] = struct.Struct('<11I')


Datagram = Hello | Welcome | Refuse | Start | Sample | Command | Bye | Stats
TYPES: dict[Kind, Any] = {t.KIND: t for t in (Hello, Welcome, Refuse, Start, Sample, Command, Bye, Stats)}
SIZES: dict[Kind, int] = {kind: HEADER.size + t.LAYOUT.size + CRC.size for kind, t in TYPES.items()}


def _text(raw: bytes) -> str:
    return raw.rstrip(b'\0').decode('utf-8', errors='replace')


def encode(datagram: Datagram, sequence: int) -> bytes:
    """The datagram's bytes: header, payload, CRC-32."""
    values: list[object] = []
    for f in dataclasses.fields(datagram):
        value = getattr(datagram, f.name)
        if isinstance(value, str):
            size = IDENTITY_BYTES if isinstance(datagram, Welcome) else TEXT_BYTES
            value = value.encode('utf-8')[:size]
        values.append(value)
    body = HEADER.pack(MAGIC, VERSION, datagram.KIND, 0, sequence & 0xFFFFFFFF) + datagram.LAYOUT.pack(*values)
    return body + CRC.pack(zlib.crc32(body))


def decode(data: bytes) -> tuple[int, Datagram]:
    """(sequence, datagram) of one received datagram.

    Raises :class:`ProtocolError` for a short or long datagram, a wrong magic, checksum, type or
    field value, and :class:`VersionError` for another protocol version.
    """
    if len(data) < HEADER.size + CRC.size:
        msg = f'datagram of {len(data)} bytes is shorter than a header and a checksum'
        raise ProtocolError(msg)
    magic, version, kind, _flags, sequence = HEADER.unpack_from(data)
    if magic != MAGIC:
        msg = f'datagram does not start with {MAGIC!r}'
        raise ProtocolError(msg)
    (crc,) = CRC.unpack_from(data, len(data) - CRC.size)
    if crc != zlib.crc32(memoryview(data)[:-CRC.size]):
        msg = 'datagram checksum does not match'
        raise ProtocolError(msg)
    if version != VERSION:
        raise VersionError(version)
    try:
        kind = Kind(kind)
    except ValueError:
        msg = f'datagram type {kind} is not a type of protocol version {VERSION}'
        raise ProtocolError(msg) from None
    if len(data) != SIZES[kind]:
        msg = f'{kind.name} datagram of {len(data)} bytes, expected {SIZES[kind]}'
        raise ProtocolError(msg)
    cls = TYPES[kind]
    fields = list(cls.LAYOUT.unpack_from(data, HEADER.size))
    try:
        if cls is Hello:
            fields[1] = Mode(fields[1])
        elif cls is Refuse:
            fields[0] = Refusal(fields[0])
        elif cls is Bye:
            fields[1] = ByeReason(fields[1])
    except ValueError:
        msg = f'{kind.name} datagram has an unknown code'
        raise ProtocolError(msg) from None
    fields = [_text(f) if isinstance(f, bytes) else f for f in fields]
    return sequence, cls(*fields)


class VersionError(ProtocolError):
    """A datagram of another protocol version."""

    def __init__(self, version: int) -> None:
        super().__init__(f'datagram of protocol version {version}, this side speaks version {VERSION}')
        self.version = version

"""The rig link's datagrams (protocol version 2): fixed sizes, little-endian, CRC-32 at the end.

Every datagram is a 12-byte header, a payload whose size the type fixes, and a 4-byte CRC-32 of
everything before it (``zlib.crc32``: reflected polynomial 0xEDB88320, register 0xFFFFFFFF, final
XOR 0xFFFFFFFF; check value 0xCBF43926 for the ASCII bytes "123456789"):

======  ====  =======================================================================
offset  type  header field
======  ====  =======================================================================
0       4s    magic ``b'PARC'``
4       u16   protocol version (:data:`VERSION`)
6       u8    datagram type (:class:`Kind`)
7       u8    flags (0; reserved)
8       u32   sequence number of the sender, +1 per datagram sent
======  ====  =======================================================================

docs/rig_protocol.md has the byte table of every payload, the checks a receiver makes and the
session's rules; this module is that table in code (one ``struct.Struct`` per type) and runs the
checks F1-F9 in the document's order (:class:`Check`). :func:`decode` never raises anything but
:class:`ProtocolError`, whatever bytes it is given; the error names the check that failed.
test/data/rig_protocol_vectors.json holds one datagram of each type as this module encodes it
(written by tools/rig_protocol_vectors.py).
"""

from __future__ import annotations

import dataclasses
import enum
import struct
import zlib
from dataclasses import dataclass
from typing import Any, ClassVar

MAGIC = b'PARC'
VERSION = 2
HEADER = struct.Struct('<4sHBBI')
CRC = struct.Struct('<I')
IDENTITY_BYTES = 32
MAX_PERIODS = 2**32 - 1
"""The most periods a session can count: WELCOME's periods and a sample's index are u32."""
TEXT_BYTES = 64


class Check(enum.IntEnum):
    """The receiver's checks on a datagram, in the order it makes them (docs/rig_protocol.md, F1-F9)."""

    LENGTH = 1
    """F1: at least a header and a checksum (16 bytes)."""
    MAGIC = 2
    """F2: the first four bytes are ``PARC``."""
    CHECKSUM = 3
    """F3: the CRC-32 of every byte before the last four equals the last four."""
    VERSION = 4
    """F4: the protocol version is this one (a failure here is :class:`VersionError`)."""
    TYPE = 5
    """F5: a datagram type of this version."""
    SIZE = 6
    """F6: the size of that type."""
    FLAGS = 7
    """F7: the header's flags byte is 0."""
    CODE = 8
    """F8: every enumerated field holds a value this version defines."""
    DIRECTION = 9
    """F9: a type this side receives."""


class ProtocolError(ValueError):
    """A datagram that is not a valid datagram of this protocol (the message says what is wrong,
    ``check`` which of the receiver's checks it failed)."""

    def __init__(self, check: Check, message: str) -> None:
        super().__init__(message)
        self.check = check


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
    SAFE_VOLTAGE = 7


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
# the bridge's own bits in rig/sample, never sent by a target (as STATUS_INTERLOCK)
STATUS_INTERLOCK_A = 64
STATUS_VENTING_A = 128
STATUS_END_POSITION = 256
COMMAND_SAFE_STATE = 1
"""COMMAND flag: put both valves in the safe state (the voltages are then the safe voltages)."""
COMMAND_FLAGS = COMMAND_SAFE_STATE
"""Every COMMAND flag this version defines; another bit set fails check F8."""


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

    session: int
    """The session of the datagram refused; 0 for a datagram of another protocol version."""
    reason: Refusal
    target_version: int
    text: str
    KIND: ClassVar[Kind] = Kind.REFUSE
    LAYOUT: ClassVar[struct.Struct] = struct.Struct(f'<IBxH{TEXT_BYTES}s')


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
TO_TARGET = frozenset({Kind.HELLO, Kind.START, Kind.COMMAND, Kind.BYE})
"""The types a target receives (check F9 at a target)."""
TO_BRIDGE = frozenset({Kind.WELCOME, Kind.REFUSE, Kind.SAMPLE, Kind.STATS, Kind.BYE})
"""The types a bridge receives (check F9 at a bridge)."""
CODES: dict[Kind, tuple[int, str, type[enum.IntEnum]]] = {
    Kind.HELLO: (1, 'mode', Mode), Kind.REFUSE: (1, 'reason', Refusal), Kind.BYE: (1, 'reason', ByeReason)}
"""The enumerated payload field of a type: its position among the payload's fields, its name, its values."""


def _text(raw: bytes) -> str:
    """A text field: UTF-8 up to the first NUL (a byte sequence that is not UTF-8 reads as U+FFFD)."""
    return raw.split(b'\0', 1)[0].decode('utf-8', errors='replace')


def _text_bytes(text: str, size: int) -> bytes:
    """``text`` as UTF-8 in at most ``size`` bytes, whole characters only (struct pads with NUL)."""
    return text.encode('utf-8')[:size].decode('utf-8', errors='ignore').encode('utf-8')


def encode(datagram: Datagram, sequence: int) -> bytes:
    """The datagram's bytes: header, payload, CRC-32."""
    values: list[object] = []
    for f in dataclasses.fields(datagram):
        value = getattr(datagram, f.name)
        if isinstance(value, str):
            value = _text_bytes(value, IDENTITY_BYTES if isinstance(datagram, Welcome) else TEXT_BYTES)
        values.append(value)
    body = HEADER.pack(MAGIC, VERSION, datagram.KIND, 0, sequence & 0xFFFFFFFF) + datagram.LAYOUT.pack(*values)
    return body + CRC.pack(zlib.crc32(body))


def decode(data: bytes, accept: frozenset[Kind] | None = None) -> tuple[int, Datagram]:
    """(sequence, datagram) of one received datagram, after the checks F1-F9 in the document's order.

    ``accept``: the types this side receives (:data:`TO_TARGET`, :data:`TO_BRIDGE`); None: every type
    (check F9 is then skipped). Raises :class:`VersionError` for another protocol version (F4) and
    :class:`ProtocolError`, naming the check, for anything else that is not a valid datagram.
    """
    if len(data) < HEADER.size + CRC.size:
        raise ProtocolError(Check.LENGTH, f'datagram of {len(data)} bytes is shorter than a header and a checksum')
    magic, version, kind, flags, sequence = HEADER.unpack_from(data)
    if magic != MAGIC:
        raise ProtocolError(Check.MAGIC, f'datagram does not start with {MAGIC!r}')
    (crc,) = CRC.unpack_from(data, len(data) - CRC.size)
    if crc != zlib.crc32(memoryview(data)[:-CRC.size]):
        raise ProtocolError(Check.CHECKSUM, 'datagram checksum does not match')
    if version != VERSION:
        raise VersionError(version)
    try:
        kind = Kind(kind)
    except ValueError:
        raise ProtocolError(Check.TYPE, f'datagram type {kind} is not a type of protocol version {VERSION}') from None
    if len(data) != SIZES[kind]:
        raise ProtocolError(Check.SIZE, f'{kind.name} datagram of {len(data)} bytes, expected {SIZES[kind]}')
    if flags != 0:
        raise ProtocolError(Check.FLAGS, f'{kind.name} datagram with header flags {flags:#04x}, expected 0')
    cls = TYPES[kind]
    fields = list(cls.LAYOUT.unpack_from(data, HEADER.size))
    if kind in CODES:
        position, name, codes = CODES[kind]
        try:
            fields[position] = codes(fields[position])
        except ValueError:
            raise ProtocolError(Check.CODE, f'{kind.name} datagram has an unknown {name} {fields[position]}') from None
    elif kind == Kind.COMMAND and fields[4] & ~COMMAND_FLAGS:
        raise ProtocolError(Check.CODE, f'COMMAND datagram with flags {fields[4]:#04x}, of which this version '
                                        f'defines {COMMAND_FLAGS:#04x} only')
    if accept is not None and kind not in accept:
        raise ProtocolError(Check.DIRECTION, f'{kind.name} datagram, a type this side never receives')
    fields = [_text(f) if isinstance(f, bytes) else f for f in fields]
    return sequence, cls(*fields)


class VersionError(ProtocolError):
    """A datagram of another protocol version (check F4)."""

    def __init__(self, version: int) -> None:
        super().__init__(Check.VERSION, f'datagram of protocol version {version}, this side speaks version {VERSION}')
        self.version = version

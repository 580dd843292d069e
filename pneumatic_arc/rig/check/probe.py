"""The checker's end of the link: a UDP socket to the target that sends what it is told, well-formed
or not, and looks at every datagram that comes back as a bridge would (checks F1-F9), and more
closely: padding and text fields (E4, E5) and the sender's sequence numbers (E7)."""

from __future__ import annotations

import contextlib
import math
import select
import socket
import struct
import time
import zlib
from dataclasses import dataclass

from pneumatic_arc.rig.bridge.udp import ANCILLARY, SO_TIMESTAMPNS, TIMESPEC
from pneumatic_arc.rig.link import protocol as p

PADS: dict[p.Kind, tuple[int, int]] = {p.Kind.REFUSE: (17, 18), p.Kind.BYE: (17, 20)}
"""Padding bytes of the types a target sends (offsets from the datagram's start, end excluded): sent as 0 (E4)."""
TEXTS: dict[p.Kind, tuple[int, int]] = {p.Kind.WELCOME: (52, 84), p.Kind.REFUSE: (20, 84)}
"""Text fields (E5): UTF-8, then NUL to the field's end."""
NAN_BITS = 0x7FF8000000000000
F64 = struct.Struct('<d')
U64 = struct.Struct('<Q')


@dataclass(frozen=True)
class Got:
    """A well-formed datagram from the target: when the checker read it (monotonic [s]), its sequence number,
    and when it reached the host (the kernel's receive time on the monotonic clock: earlier than ``at`` when
    it waited in the socket while the checker was busy)."""

    at: float
    sequence: int
    datagram: p.Datagram
    data: bytes
    arrived: float = math.nan


def raw(kind: int, payload: bytes, *, sequence: int, version: int = p.VERSION, flags: int = 0,
        magic: bytes = p.MAGIC, crc_xor: int = 0) -> bytes:
    """A datagram assembled field by field (for the malformed ones): header, payload, CRC-32 XOR ``crc_xor``."""
    body = p.HEADER.pack(magic, version, kind, flags, sequence & 0xFFFFFFFF) + payload
    return body + p.CRC.pack(zlib.crc32(body) ^ crc_xor)


def _arrived(ancillary: list[tuple[int, int, bytes]], read_s: float, read_ns: int) -> float:
    """Monotonic time a datagram reached the host: its kernel timestamp (wall clock) moved onto the monotonic
    clock by the two clocks read together, else ``read_s``."""
    for level, kind, data in ancillary:
        if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPNS and len(data) >= TIMESPEC.size:
            sec, nsec = TIMESPEC.unpack_from(data)
            return min(read_s, read_s - (read_ns - sec * 1_000_000_000 - nsec) * 1e-9)
    return read_s


def with_crc(body: bytes) -> bytes:
    """``body`` and its CRC-32: a datagram whose checksum is right whatever else is wrong."""
    return body + p.CRC.pack(zlib.crc32(body))


class Probe:
    """A socket connected to the target (it hears nobody else), with its own sequence numbers."""

    def __init__(self, address: tuple[str, int]) -> None:
        self.address = address
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        with contextlib.suppress(OSError):  # Linux: the kernel's receive time of each datagram
            self.sock.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
        self.sock.connect(address)
        self.sock.setblocking(False)
        self.sequence = 0
        self.problems: list[str] = []
        """What the target's datagrams broke (E, F): for the check 'E datagrams'."""
        self.received = 0
        self.sent_at = 0.0
        """Monotonic time the newest datagram was sent: on a clean link the target heard it after this."""
        self._last_sequence: int | None = None
        self._restarted = False
        self._buffer = bytearray(4096)

    def close(self) -> None:
        self.sock.close()

    def restarted(self) -> None:
        """The target was restarted: its sequence numbers begin again from 0 (E7), once, whatever the old
        target still sent on its way down."""
        self._restarted = True

    def next_sequence(self) -> int:
        sequence, self.sequence = self.sequence, self.sequence + 1
        return sequence

    def send(self, datagram: p.Datagram) -> bytes:
        data = p.encode(datagram, self.next_sequence())
        self.send_raw(data)
        return data

    def send_raw(self, data: bytes) -> None:
        self.sent_at = time.monotonic()
        with contextlib.suppress(OSError):  # nothing listens (ICMP): the target's silence says the rest
            self.sock.send(data)

    def receive(self, timeout_s: float) -> Got | None:
        """The next well-formed datagram within ``timeout_s``; a malformed one is noted and skipped."""
        end = time.monotonic() + timeout_s
        while True:
            remaining = end - time.monotonic()
            try:
                n, ancillary, _, _ = self.sock.recvmsg_into([self._buffer], ANCILLARY)
            except (BlockingIOError, InterruptedError):
                if remaining <= 0 or not select.select((self.sock,), (), (), remaining)[0]:
                    return None
                continue
            except OSError:  # ConnectionRefusedError: an earlier datagram found nobody listening
                if remaining <= 0:
                    return None
                time.sleep(min(remaining, 0.01))
                continue
            at, now_ns = time.monotonic(), time.time_ns()
            data = bytes(self._buffer[:n])
            got = self._look_at(data, at, _arrived(ancillary, at, now_ns))
            if got is not None:
                return got

    def _look_at(self, data: bytes, at: float, arrived: float) -> Got | None:
        """Decode as a bridge does (F1-F9) and look at what the bridge does not (E3-E5, E7)."""
        self.received += 1
        try:
            sequence, datagram = p.decode(data, p.TO_BRIDGE)
        except p.ProtocolError as exc:
            self.problems.append(f'F{int(exc.check)}: {exc}')
            return None
        kind = datagram.KIND
        if kind in PADS:
            lo, hi = PADS[kind]
            if any(data[lo:hi]):
                self.problems.append(f'E4: {kind.name} with padding bytes {data[lo:hi].hex()} at offset {lo}')
        if kind in TEXTS:
            lo, hi = TEXTS[kind]
            text = data[lo:hi]
            end = text.find(b'\0')
            if end >= 0 and any(text[end:]):
                self.problems.append(f'E5: {kind.name} text field has bytes after its first NUL')
        if isinstance(datagram, p.Sample):
            for offset in range(28, 68, 8):  # the five f64 readings; then the two applied voltages
                self._nan_bits(data, offset, kind)
            for offset in (76, 84):
                self._nan_bits(data, offset, kind)
        if self._last_sequence is not None and not 0 < (sequence - self._last_sequence) % 2**32 < 2**31:
            if self._restarted:
                self._restarted = False  # the restarted target's first datagram
            else:
                self.problems.append(f'E7: {kind.name} with sequence {sequence} after {self._last_sequence}')
        self._last_sequence = sequence
        return Got(at, sequence, datagram, data, arrived)

    def _nan_bits(self, data: bytes, offset: int, kind: p.Kind) -> None:
        (value,) = F64.unpack_from(data, offset)
        if math.isnan(value) and U64.unpack_from(data, offset)[0] != NAN_BITS:
            self.problems.append(f'E3: {kind.name} NaN at offset {offset} is not 0x7FF8000000000000')

    def collect(self, seconds: float) -> list[Got]:
        """Every well-formed datagram within ``seconds``."""
        end = time.monotonic() + seconds
        got = []
        while (remaining := end - time.monotonic()) > 0:
            one = self.receive(remaining)
            if one is not None:
                got.append(one)
        return got

    def first(self, kind: type[p.Datagram], session: int, timeout_s: float) -> tuple[Got | None, list[Got]]:
        """The first datagram of type ``kind`` and session ``session`` within ``timeout_s``, and what came before."""
        end = time.monotonic() + timeout_s
        others: list[Got] = []
        while (remaining := end - time.monotonic()) > 0:
            one = self.receive(remaining)
            if one is None:
                break
            if isinstance(one.datagram, kind) and one.datagram.session == session:
                return one, others
            others.append(one)
        return None, others

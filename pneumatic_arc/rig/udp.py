"""The bridge's side of the UDP link to a real-time I/O target (``backend:=udp``).

No thread of its own: the bridge's loop blocks in :meth:`UdpBackend.wait` (a ``select`` on the
socket, the interpreter released) when it has nothing else to do, and :meth:`UdpBackend.read`
takes what the socket holds without blocking. A receiving thread would have to win the
interpreter from the executor's thread before it could publish a sample; composed, that wait was
0.47 / 3.31 ms (p50 / p99, docs/explanation/realtime.md). Samples whose index is not newer than
the last (duplicated, reordered, late) are dropped and counted; a bad datagram is counted and
dropped. In lockstep the target re-sends a sample it has no answer to; the backend then re-sends
its answer, if it has one.
"""

from __future__ import annotations

import contextlib
import dataclasses
import ipaddress
import random
import select
import socket
import struct
import time
from collections import deque

from pneumatic_arc.rig import protocol as p
from pneumatic_arc.rig.backend import Backend, LinkSetup, Reading, RigError, TargetInfo

SO_TIMESTAMPNS = 35
"""Linux: the kernel stamps each datagram it receives (``SCM_TIMESTAMPNS``, a wall-clock timespec)."""
TIMESPEC = struct.Struct('@qq')
"""struct timespec (tv_sec, tv_nsec) as the host lays it out."""
ANCILLARY = socket.CMSG_SPACE(TIMESPEC.size)
RETRY_S = 0.2
"""HELLO and START are re-sent this often until answered."""
END_LINGER_S = 0.05
"""After the target's first BYE (FINISHED) the session is finished this much later: the target sends
its STATS and BYE three times, and a copy that a link delayed or an earlier one it lost still counts."""


def parse_address(text: str, *, any_port: bool = False) -> tuple[str, int]:
    """(host, port) of 'udp://HOST:PORT' or 'HOST:PORT' (port 0 too where ``any_port``); ValueError otherwise."""
    rest = text[len('udp://'):] if text.startswith('udp://') else text
    host, sep, port = rest.rpartition(':')
    if not sep or not host or '/' in host or not port.isdigit() or not (0 if any_port else 1) <= int(port) < 65536:
        msg = f'{text!r} is not a rig address of the form udp://HOST:PORT'
        raise ValueError(msg)
    return host, int(port)


def resolve_address(text: str, *, any_port: bool = False) -> tuple[str, int]:
    """(IPv4 address, port) of a rig address (:func:`parse_address`) whose host is an IPv4 address or
    a name that resolves to one; otherwise a ValueError that names the address and says why. The
    link is IPv4 (the socket is ``AF_INET``): an IPv6 address is refused, not tried."""
    host, port = parse_address(text, any_port=any_port)
    bare = host.removeprefix('[').removesuffix(']')
    if ':' in bare:
        msg = f'{text!r}: {bare} is an IPv6 address; the rig link is IPv4 (udp://A.B.C.D:PORT, or a host name with one)'
        raise ValueError(msg)
    if all(part.isdigit() for part in host.split('.')):  # meant as a dotted quad: never looked up as a name
        try:
            ipaddress.IPv4Address(host)
        except ValueError:
            msg = f'{text!r}: {host} is not an IPv4 address (four numbers 0..255, as in 192.168.1.50)'
            raise ValueError(msg) from None
        return host, port
    try:
        found = socket.getaddrinfo(host, port, socket.AF_INET, socket.SOCK_DGRAM)
    except (socket.gaierror, UnicodeError) as exc:
        why = exc.strerror if isinstance(exc, socket.gaierror) else 'not a valid host name'
        msg = f'{text!r}: the host name {host} does not resolve to an IPv4 address ({why})'
        raise ValueError(msg) from None
    return str(found[0][4][0]), port


class UdpBackend(Backend):
    """An I/O target at ``address`` that speaks docs/rig_protocol.md."""

    def __init__(self, address: tuple[str, int], *, open_timeout_s: float = 5.0,
                 silence_timeout_s: float = 1.0) -> None:
        super().__init__()
        self.address = address
        self.open_timeout_s = open_timeout_s
        self.silence_timeout_s = silence_timeout_s
        self.session = random.SystemRandom().randrange(1, 2**32)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        with contextlib.suppress(OSError):  # not Linux: no arrival time, the rest is the same
            self.sock.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
        self.sock.connect(address)
        self._sequence = 0
        self._mode = p.Mode.REALTIME
        self._samples: deque[Reading] = deque(maxlen=1)
        self._last_index = -1
        self._answered: tuple[int, bytes] | None = None
        self._started = False
        self._last_start = 0.0
        self._buffer = bytearray(2048)
        self.last_heard = time.monotonic()
        self.info: TargetInfo | None = None
        self._bye_at: float | None = None

    @property
    def name(self) -> str:
        return f'udp://{self.address[0]}:{self.address[1]}'

    def _send(self, datagram: p.Datagram) -> bytes:
        data = p.encode(datagram, self._sequence)
        self._sequence += 1
        with contextlib.suppress(OSError):  # nobody listening yet (ICMP port unreachable): retry or watchdog
            self.sock.send(data)
        return data

    def open(self, setup: LinkSetup) -> TargetInfo:
        self._mode = p.Mode.LOCKSTEP if setup.mode == 'lockstep' else p.Mode.REALTIME
        hello = p.Hello(self.session, self._mode, round(setup.period_s * 1e9), round(setup.watchdog_s * 1e3),
                        setup.safe_voltage_v, setup.safe_voltage_v)
        deadline = time.monotonic() + self.open_timeout_s
        buffer = bytearray(2048)
        while time.monotonic() < deadline:
            self._send(hello)
            self.sock.settimeout(RETRY_S)
            try:
                n = self.sock.recv_into(buffer)
            except TimeoutError:
                continue
            except ConnectionRefusedError:
                time.sleep(RETRY_S)  # nothing listens there (yet)
                continue
            try:
                _, reply = p.decode(bytes(buffer[:n]))
            except p.VersionError as exc:
                msg = (f'the target at {self.name} speaks rig protocol version {exc.version}, this bridge speaks '
                       f'version {p.VERSION}; update one of them.')
                raise RigError(msg) from None
            except p.ProtocolError:
                self.link.bad_datagrams += 1
                continue
            if isinstance(reply, p.Refuse):
                if reply.reason == p.Refusal.VERSION:
                    msg = (f'the target at {self.name} speaks rig protocol version {reply.target_version}, this '
                           f'bridge speaks version {p.VERSION}; update one of them.')
                else:
                    msg = f'the target at {self.name} refused the session: {reply.text}.'
                raise RigError(msg)
            if isinstance(reply, p.Welcome) and reply.session == self.session:
                self.info = TargetInfo(reply.identity, reply.period_ns * 1e-9, reply.watchdog_ms * 1e-3, reply.periods,
                                       reply.min_voltage_v, reply.max_voltage_v,
                                       reply.max_pressure_pa if reply.max_pressure_pa > 0.0 else None)
                self.sock.setblocking(False)
                return self.info
        msg = (f'no answer from a rig target at {self.name} within {self.open_timeout_s:g} s; is '
               '`pneumatic-arc rig-target` (or your target) listening there?')
        raise RigError(msg)

    def start(self) -> None:
        self._started = True
        self.last_heard = self._last_start = time.monotonic()
        self._send(p.Start(self.session))

    waits = True

    def wait(self, until_s: float) -> None:
        """Block until a datagram is there or the monotonic time ``until_s``; then take what came."""
        timeout = until_s - time.monotonic()
        if self._bye_at is not None:
            timeout = min(timeout, self._bye_at + END_LINGER_S - time.monotonic())
        if timeout > 0.0:
            with contextlib.suppress(OSError, ValueError):  # closed meanwhile
                select.select((self.sock,), (), (), timeout)
        self._take()

    def _take(self) -> None:
        """Decode every datagram the socket holds (never blocks), then see to re-sends and silence."""
        buffer = self._buffer
        while True:
            try:
                n, ancillary, _, _ = self.sock.recvmsg_into([buffer], ANCILLARY)
                received_s, now_ns = time.monotonic(), time.time_ns()
            except (BlockingIOError, InterruptedError):
                break
            except ConnectionRefusedError:  # an earlier datagram found nobody listening (ICMP)
                continue
            except OSError:
                return  # closed
            try:
                _, datagram = p.decode(bytes(buffer[:n]))
            except p.ProtocolError:
                self.link.bad_datagrams += 1
                continue
            arrived_s = None
            for level, kind, data in ancillary:
                if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPNS and len(data) >= TIMESPEC.size:
                    sec, nsec = TIMESPEC.unpack_from(data)
                    arrived_s = received_s - (now_ns - sec * 1_000_000_000 - nsec) * 1e-9
            self._on_datagram(datagram, received_s, arrived_s)
        self._housekeeping(time.monotonic())

    def _housekeeping(self, now: float) -> None:
        """START or the last command again when nothing is heard; a silent target; the end of a session."""
        if self._started and now - max(self.last_heard, self._last_start) > RETRY_S:
            # nothing heard: START again before the first sample, else the last command again, so that a
            # target that restarted in between answers that it knows no such session
            self._last_start = now
            answered = self._answered
            if self._last_index < 0 or answered is None:
                self._send(p.Start(self.session))
            else:
                with contextlib.suppress(OSError):
                    self.sock.send(answered[1])
        if self._started and not self.finished and self.failure is None \
                and now - self.last_heard > self.silence_timeout_s:
            self.failure = (f'the rig target at {self.name} has been silent for {now - self.last_heard:.1f} s '
                            '(gone, or the link is cut)')
        if self._bye_at is not None and not self.finished and now - self._bye_at >= END_LINGER_S:
            self.finished = True

    def _on_datagram(self, d: p.Datagram, received_s: float, arrived_s: float | None) -> None:
        if isinstance(d, p.Refuse) and d.reason == p.Refusal.NO_SESSION and self._started:
            self.failure = (f'the rig target at {self.name} no longer knows this session (it was restarted); '
                            'stopping')
            return
        if getattr(d, 'session', None) != self.session:
            self.link.stale_samples += isinstance(d, p.Sample)
            return
        self.last_heard = time.monotonic()
        if isinstance(d, p.Stats):
            # the target's own account of the session (sent before its BYE): into the bridge's statistics
            fields = dataclasses.fields(d)
            self.link.extra['target'] = {f.name: getattr(d, f.name) for f in fields if f.name != 'session'}
        elif isinstance(d, p.Bye):
            if d.reason == p.ByeReason.FINISHED or self._bye_at is not None:
                # a copy of its STATS may still come, and bad copies the link made: listen a moment longer
                if self._bye_at is None:
                    self._bye_at = time.monotonic()
                return
            self.finished = True
        elif isinstance(d, p.Sample):
            if d.index <= self._last_index:
                self.link.stale_samples += 1
                answered = self._answered
                if d.index == self._last_index and answered is not None and answered[0] == d.index:
                    # lockstep: the target did not get our answer; say it again
                    self.link.command_resends += 1
                    with contextlib.suppress(OSError):
                        self.sock.send(answered[1])
                return
            if self._last_index >= 0:
                self.link.lost_samples += d.index - self._last_index - 1
            self._last_index = d.index
            self.link.samples += 1
            self.link.superseded_samples += len(self._samples)
            self._samples.append(Reading(d.index, d.target_time_ns, d.pressure_a_pa, d.pressure_b_pa,
                                         d.supply_pressure_pa, d.position_m, d.velocity_m_per_s, d.status,
                                         d.applied_valve_a_v, d.applied_valve_b_v,
                                         received_s=received_s, arrived_s=arrived_s))

    def read(self) -> Reading | None:
        if not self._samples:
            self._take()
        try:
            return self._samples.popleft()
        except IndexError:
            return None

    def write(self, index: int, valve_a_v: float, valve_b_v: float, *, safe: bool = False) -> None:
        data = self._send(p.Command(self.session, index, valve_a_v, valve_b_v, p.COMMAND_SAFE_STATE if safe else 0))
        self._answered = (index, data)
        self.link.commands_sent += 1

    def close(self) -> None:
        if self.info is not None and not self.finished:
            for _ in range(3):
                self._send(p.Bye(self.session, p.ByeReason.STOPPED))
        self.sock.close()

"""The bridge's side of the UDP link to a real-time I/O target (``backend:=udp``).

No thread of its own: the bridge's loop blocks in :meth:`UdpBackend.wait` (a ``select`` on the
socket, the interpreter released) when it has nothing else to do, and :meth:`UdpBackend.read`
takes what the socket holds without blocking. A receiving thread would have to win the
interpreter from the executor's thread before it could publish a sample; composed, that wait was
0.47 / 3.31 ms (p50 / p99, docs/explanation/realtime.md).

It follows the bridge's rules of docs/rig_protocol.md (B1-B10, H1-H5; the names are the
document's): the handshake and its checks of the WELCOME, the keep-alive and the START probe, one
COMMAND per sample index in rising order (and again only when the target re-sends a sample it
has an answer to), the end of a session with BYE and the target's STATS, and the failures (a
silent target, a REFUSE, another protocol version, the target's BYE 2), after which it sends BYE
and nothing else.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import random
import select
import socket
import struct
import time
from collections import deque

from pneumatic_arc.experiment.scenario import Scenario
from pneumatic_arc.rig.bridge.backend import Backend, LinkSetup, Reading, RigError, TargetInfo
from pneumatic_arc.rig.bridge.params import BridgeParams
from pneumatic_arc.rig.link import protocol as p
from pneumatic_arc.rig.link.address import resolve_address

SO_TIMESTAMPNS = 35
"""Linux: the kernel stamps each datagram it receives (``SCM_TIMESTAMPNS``, a wall-clock timespec)."""
TIMESPEC = struct.Struct('@qq')
"""struct timespec (tv_sec, tv_nsec) as the host lays it out."""
ANCILLARY = socket.CMSG_SPACE(TIMESPEC.size)
RETRY_S = 0.2
"""HELLO is re-sent this often until answered (H1); after START, a target not heard for this long gets a START
again (B2: the probe a restarted target answers with REFUSE 5)."""
KEEPALIVE_S = 1.0
"""The bridge sends a datagram of the session at least this often (B2: HELLO before START, START after)."""
END_LINGER_S = 0.05
"""After the target's first BYE the session is finished this much later: the target sends its STATS and BYE
three times, and a copy that a link delayed or an earlier one it lost still counts (B7)."""
BYE_COPIES = 3
BYE_SPACING_S = 0.01
"""The bridge's BYE goes out :data:`BYE_COPIES` times this far apart (B8)."""
END_WAIT_S = 0.2
"""After its own BYE the bridge waits this long at most for the target's STATS and BYE (B8)."""


class UdpBackend(Backend):
    """An I/O target at ``address`` that speaks docs/rig_protocol.md."""

    waits = True
    rig_ends_session = True

    @classmethod
    def check(cls, params: BridgeParams) -> None:
        """``rig_address``: udp://HOST:PORT with an IPv4 address or a name that resolves to one."""
        try:
            resolve_address(params.rig_address)
        except ValueError as exc:
            raise ValueError(f'plant_node: rig_address {exc}.') from None

    @classmethod
    def create(cls, params: BridgeParams, scenario: Scenario) -> UdpBackend:
        del scenario
        return cls(resolve_address(params.rig_address), silence_timeout_s=params.rig_silence_timeout_s)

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
        self._hello: p.Hello | None = None
        self._samples: deque[Reading] = deque(maxlen=1)
        self._last_index = -1
        self._copies_heard: set[int] = set()
        """The sequence numbers of the copies of the newest sample heard: one heard again is a copy the link made."""
        self._answered: tuple[int, p.Command] | None = None
        """The newest sample answered and the COMMAND that answered it (B3, B4)."""
        self._started = False
        self._probed_at = 0.0
        self._sent_at = 0.0
        self._buffer = bytearray(2048)
        self.last_heard = time.monotonic()
        self.info: TargetInfo | None = None
        self._bye_at: float | None = None
        """When the target's first BYE came (B7)."""
        self._ending_at: float | None = None
        """When the bridge sent its first BYE (B8)."""
        self._byes_sent = 0

    @property
    def name(self) -> str:
        return f'udp://{self.address[0]}:{self.address[1]}'

    def _send(self, datagram: p.Datagram) -> None:
        data = p.encode(datagram, self._sequence)
        self._sequence += 1
        self._sent_at = time.monotonic()
        with contextlib.suppress(OSError):  # nobody listening yet (ICMP port unreachable): retry or watchdog
            self.sock.send(data)

    def _version_sentence(self, version: int) -> str:
        return (f'the target at {self.name} speaks rig protocol version {version}, this bridge speaks version '
                f'{p.VERSION}; update one of them.')

    def open(self, setup: LinkSetup) -> TargetInfo:
        mode = p.Mode.LOCKSTEP if setup.mode == 'lockstep' else p.Mode.REALTIME
        hello = self._hello = p.Hello(self.session, mode, round(setup.period_s * 1e9), round(setup.watchdog_s * 1e3),
                                      setup.safe_voltage_v, setup.safe_voltage_v)
        deadline = time.monotonic() + self.open_timeout_s
        buffer = bytearray(2048)
        while time.monotonic() < deadline:
            self._send(hello)  # H1: every RETRY_S until answered
            self.sock.settimeout(RETRY_S)
            try:
                n = self.sock.recv_into(buffer)
            except TimeoutError:
                continue
            except ConnectionRefusedError:
                time.sleep(RETRY_S)  # nothing listens there (yet)
                continue
            try:
                _, reply = p.decode(bytes(buffer[:n]), p.TO_BRIDGE)
            except p.VersionError as exc:
                self.link.bad_datagrams += 1
                raise RigError(self._version_sentence(exc.version)) from None
            except p.ProtocolError:
                self.link.bad_datagrams += 1
                continue
            if isinstance(reply, p.Refuse) and reply.session in (self.session, 0):  # H5
                if reply.reason == p.Refusal.VERSION:
                    raise RigError(self._version_sentence(reply.target_version))
                msg = f'the target at {self.name} refused the session: {reply.text}.'
                raise RigError(msg)
            if isinstance(reply, p.Welcome) and reply.session == self.session:
                self._check_welcome(reply, hello)
                self.info = TargetInfo(reply.identity, reply.period_ns * 1e-9, reply.watchdog_ms * 1e-3, reply.periods,
                                       reply.min_voltage_v, reply.max_voltage_v,
                                       reply.max_pressure_pa if reply.max_pressure_pa > 0.0 else None)
                self.sock.setblocking(False)
                return self.info
        msg = (f'no answer from a rig target at {self.name} within {self.open_timeout_s:g} s; is '
               '`pneumatic-arc rig-target` (or your target) listening there?')
        raise RigError(msg)

    def _check_welcome(self, w: p.Welcome, hello: p.Hello) -> None:
        """H4: the period and the watchdog asked for, a voltage range in 0..10 V that holds the safe voltage;
        else the bridge ends the target's session (BYE) and says why in one sentence."""
        lo, hi, safe = w.min_voltage_v, w.max_voltage_v, hello.safe_voltage_b_v
        problem = None
        if w.period_ns != hello.period_ns:
            problem = (f'samples every {w.period_ns} ns, the bridge asked for {hello.period_ns} ns: give the scenario '
                       "the target's period (its control_rate) or the target the scenario's")
        elif w.watchdog_ms != hello.watchdog_ms:
            problem = (f'would apply a watchdog of {w.watchdog_ms} ms, the bridge asked for {hello.watchdog_ms} ms '
                       '(command_timeout_s): a target applies the watchdog it is asked for, or refuses it')
        elif not 0.0 <= lo < hi <= 10.0:
            problem = f'allows valve voltages {lo:g}..{hi:g} V, not a range within 0..10 V'
        elif not lo <= safe <= hi:
            problem = (f'allows valve voltages {lo:g}..{hi:g} V, which leave out the safe voltage {safe:g} V '
                       '(safe_voltage_v)')
        if problem is not None:
            self.info = None
            self._send_byes()
            msg = f'the target at {self.name} {problem}.'
            raise RigError(msg)

    def start(self) -> None:
        self._started = True
        self.last_heard = self._probed_at = time.monotonic()
        self._send(p.Start(self.session))

    def wait(self, until_s: float) -> None:
        """Block until a datagram is there, the monotonic time ``until_s`` or the next BYE copy or end; then take
        what came."""
        now = time.monotonic()
        timeout = until_s - now
        if self._bye_at is not None:
            timeout = min(timeout, self._bye_at + END_LINGER_S - now)
        elif self._ending_at is not None:
            timeout = min(timeout, self._ending_at + BYE_SPACING_S * self._byes_sent - now)
        if timeout > 0.0:
            with contextlib.suppress(OSError, ValueError):  # closed meanwhile
                select.select((self.sock,), (), (), timeout)
        self._take()

    def _take(self) -> None:
        """Decode every datagram the socket holds (never blocks), then see to probes, silence and the end."""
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
                sequence, datagram = p.decode(bytes(buffer[:n]), p.TO_BRIDGE)
            except p.VersionError as exc:
                self.link.bad_datagrams += 1
                self._fail(f'{self._version_sentence(exc.version)[:-1]} (the target was restarted with other '
                           'firmware; it holds its valves in the safe state outside this session)')
                continue
            except p.ProtocolError:
                self.link.bad_datagrams += 1
                continue
            arrived_s = None
            for level, kind, data in ancillary:
                if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPNS and len(data) >= TIMESPEC.size:
                    sec, nsec = TIMESPEC.unpack_from(data)
                    arrived_s = received_s - (now_ns - sec * 1_000_000_000 - nsec) * 1e-9
            self._on_datagram(datagram, sequence, received_s, arrived_s)
        self._housekeeping(time.monotonic())

    def _fail(self, sentence: str) -> None:
        """B9: the link is lost for good (the first reason counts); the node ends the session."""
        if self.failure is None and not self.finished and self._ending_at is None and self._bye_at is None:
            self.failure = sentence

    def _housekeeping(self, now: float) -> None:
        """B2's keep-alive and probe, B6's silence, B7's and B8's end of a session."""
        running = self._started and not self.finished and self.failure is None and self._ending_at is None
        if self.info is not None and not self._started and now - self._sent_at >= KEEPALIVE_S and self._hello:
            self._send(self._hello)
        if running and (now - max(self.last_heard, self._probed_at) > RETRY_S or now - self._sent_at >= KEEPALIVE_S):
            self._probed_at = now
            self._send(p.Start(self.session))
        if running and now - self.last_heard > self.silence_timeout_s:
            watchdog_ms = round(self.info.watchdog_s * 1e3) if self.info is not None else 0
            self._fail(f'the rig target at {self.name} has been silent for {now - self.last_heard:.1f} s (gone, or '
                       f'the link is cut); its watchdog holds both valves in the safe state from {watchdog_ms} ms '
                       'after the last command it took')
        if self._ending_at is not None and self._bye_at is None and not self.finished:
            if self._byes_sent < BYE_COPIES and now - self._ending_at >= BYE_SPACING_S * self._byes_sent:
                self._send(p.Bye(self.session, p.ByeReason.STOPPED))
                self._byes_sent += 1
            if now - self._ending_at >= END_WAIT_S:
                self.finished = True  # no account from the target: its STATS are not in the statistics
        if self._bye_at is not None and not self.finished and now - self._bye_at >= END_LINGER_S:
            self.finished = True

    def _on_datagram(self, d: p.Datagram, sequence: int, received_s: float, arrived_s: float | None) -> None:
        if d.session != self.session:
            self.link.stale_samples += isinstance(d, p.Sample)
            return
        self.last_heard = time.monotonic()
        if isinstance(d, p.Refuse):
            if d.reason == p.Refusal.NO_SESSION:
                self._fail(f'the rig target at {self.name} no longer knows this session (it was restarted) and '
                           'holds its valves in the safe state; stopping')
            else:
                self._fail(f'the rig target at {self.name} refused this session: {d.text}')
        elif isinstance(d, p.Stats):
            # the target's own account of the session (sent with its BYE): into the bridge's statistics (B10)
            fields = dataclasses.fields(d)
            self.link.extra['target'] = {f.name: getattr(d, f.name) for f in fields if f.name != 'session'}
        elif isinstance(d, p.Bye):
            self._on_bye(d)
        elif isinstance(d, p.Sample):
            self._on_sample(d, sequence, received_s, arrived_s)

    def _on_bye(self, d: p.Bye) -> None:
        if d.reason == p.ByeReason.FINISHED or self._ending_at is not None or self._bye_at is not None:
            # a copy of its STATS may still come, and bad copies the link made: listen a moment longer (B7)
            if self._bye_at is None:
                self._bye_at = time.monotonic()
            return
        self._fail(f'the rig target at {self.name} ended the session ({d.reason.name.lower()}, BYE {int(d.reason)}) '
                   'and holds its valves in the safe state')

    def _on_sample(self, d: p.Sample, sequence: int, received_s: float, arrived_s: float | None) -> None:
        if d.index <= self._last_index:
            self.link.stale_samples += 1
            if d.index != self._last_index or sequence in self._copies_heard:
                return  # an older sample, or a copy the link made of one heard
            self._copies_heard.add(sequence)
            answered = self._answered
            if answered is not None and answered[0] == d.index and self._ending_at is None:
                # the target re-sent it (R1, L3: a new sequence number), so it did not get our answer (B3): say it
                # again, a new datagram of the same payload
                self.link.command_resends += 1
                self._send(answered[1])
            return
        if self._last_index >= 0:
            self.link.lost_samples += d.index - self._last_index - 1
        self._last_index = d.index
        self._copies_heard = {sequence}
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
        """B4: one COMMAND per sample index, in rising order, within the WELCOME's range (a NaN: the safe state)."""
        if (self._answered is not None and index <= self._answered[0]) or self._ending_at is not None \
                or self.finished or self._hello is None:
            return  # answered already (the target would drop it as stale), or the session is ending
        if not (math.isfinite(valve_a_v) and math.isfinite(valve_b_v)):
            valve_a_v, valve_b_v, safe = self._hello.safe_voltage_a_v, self._hello.safe_voltage_b_v, True
        if self.info is not None:
            lo, hi = self.info.min_voltage_v, self.info.max_voltage_v
            valve_a_v, valve_b_v = min(max(valve_a_v, lo), hi), min(max(valve_b_v, lo), hi)
        command = p.Command(self.session, index, valve_a_v, valve_b_v, p.COMMAND_SAFE_STATE if safe else 0)
        self._send(command)
        self._answered = (index, command)
        self.link.commands_sent += 1

    def end(self) -> None:
        """B8: end the session with BYE; ``finished`` once the target's STATS and BYE are in (0.2 s at most)."""
        if self.info is None or self.finished or self._ending_at is not None or self._bye_at is not None:
            return
        self._ending_at = time.monotonic()
        self._send(p.Bye(self.session, p.ByeReason.STOPPED))
        self._byes_sent = 1

    def _send_byes(self) -> None:
        """The BYE copies still due, 10 ms apart (B8), at once: the socket closes next."""
        for copy in range(self._byes_sent, BYE_COPIES):
            if copy:
                time.sleep(BYE_SPACING_S)
            self._send(p.Bye(self.session, p.ByeReason.STOPPED))
        self._byes_sent = BYE_COPIES

    def close(self) -> None:
        if self.info is not None and self._bye_at is None:
            self._send_byes()  # the target has not ended the session itself: it ends on the first that reaches it
        self.sock.close()

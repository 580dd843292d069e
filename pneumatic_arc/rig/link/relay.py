"""A seeded fault-injecting UDP relay between a bridge and a target (the kernel here has no netem).

Each datagram, in each direction, is independently lost, corrupted (one byte flipped),
duplicated, held back behind the next one (reordered) or delayed, with the given probabilities;
``cut`` drops everything until it is lifted. The draws come from one ``random.Random(seed)``, so a
seed gives the same faults for the same traffic.
"""

from __future__ import annotations

import heapq
import random
import select
import socket
import threading
import time
from dataclasses import dataclass


@dataclass(frozen=True)
class Faults:
    """Per-datagram fault probabilities (0..1) and the delay of a delayed datagram [s]."""

    loss: float = 0.0
    corrupt: float = 0.0
    duplicate: float = 0.0
    reorder: float = 0.0
    delay: float = 0.0
    delay_s: float = 0.005


class FaultyRelay:
    """Listens on ``listen`` for the bridge and forwards to ``target``, injecting :class:`Faults`."""

    def __init__(self, target: tuple[str, int], faults: Faults, *, seed: int = 0,
                 listen: tuple[str, int] = ('127.0.0.1', 0)) -> None:
        self.faults = faults
        self.rng = random.Random(seed)
        self.front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.front.bind(listen)
        self.back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.back.connect(target)
        self.bridge: tuple[str, int] | None = None
        self.cut = False
        kinds = ('forwarded', 'lost', 'corrupted', 'duplicated', 'reordered', 'delayed')
        self.directions: tuple[dict[str, int], dict[str, int]] = ({k: 0 for k in kinds}, {k: 0 for k in kinds})
        """What happened to the datagrams bridge -> target [0] and target -> bridge [1]."""
        self._held: dict[int, tuple[bytes, int] | None] = {0: None, 1: None}
        self._due: list[tuple[float, int, int, bytes]] = []
        self._n = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name='faulty-relay', daemon=True)

    @property
    def counts(self) -> dict[str, int]:
        """Both directions together."""
        return {k: self.directions[0][k] + self.directions[1][k] for k in self.directions[0]}

    @property
    def address(self) -> tuple[str, int]:
        host, port = self.front.getsockname()[:2]
        return host, port

    def __enter__(self) -> FaultyRelay:
        self._thread.start()
        return self

    def __exit__(self, *_: object) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self.front.close()
        self.back.close()

    def _out(self, direction: int, data: bytes) -> None:
        try:
            if direction == 0:
                self.back.send(data)
            elif self.bridge is not None:
                self.front.sendto(data, self.bridge)
        except OSError:
            pass

    def _forward(self, direction: int, data: bytes) -> None:
        """One datagram through the faults; ``counts`` count datagrams as they leave (a duplicated
        corrupted one is two corrupted datagrams)."""
        f, r = self.faults, self.rng.random
        counts = self.directions[direction]
        if self.cut or r() < f.loss:
            counts['lost'] += 1
            return
        corrupted = r() < f.corrupt
        if corrupted:
            i = self.rng.randrange(len(data))
            data = data[:i] + bytes([data[i] ^ (1 << self.rng.randrange(8))]) + data[i + 1:]
        copies = 2 if r() < f.duplicate else 1
        counts['duplicated'] += copies - 1
        counts['corrupted'] += copies if corrupted else 0
        if r() < f.delay:
            counts['delayed'] += 1
            for _ in range(copies):
                self._n += 1
                heapq.heappush(self._due, (time.monotonic() + f.delay_s, self._n, direction, data))
            return
        if self._held[direction] is None and r() < f.reorder:
            counts['reordered'] += 1
            self._held[direction] = (data, copies)  # goes out after the next datagram of this direction
            return
        for _ in range(copies):
            self._out(direction, data)
        counts['forwarded'] += 1
        held, self._held[direction] = self._held[direction], None
        if held is not None:
            for _ in range(held[1]):
                self._out(direction, held[0])

    def _run(self) -> None:
        while not self._stop.is_set():
            timeout = 0.01
            if self._due:
                timeout = max(0.0, min(timeout, self._due[0][0] - time.monotonic()))
            ready = select.select((self.front, self.back), (), (), timeout)[0]
            for sock in ready:
                try:
                    data, addr = sock.recvfrom(2048)
                except OSError:
                    continue
                if sock is self.front:
                    self.bridge = addr
                    self._forward(0, data)
                else:
                    self._forward(1, data)
            while self._due and self._due[0][0] <= time.monotonic():
                _, _, direction, data = heapq.heappop(self._due)
                self._out(direction, data)

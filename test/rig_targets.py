"""The rig targets the end-to-end rig tests run against, one command line for each.

- ``python``: ``pneumatic-arc rig-target SCENARIO`` (the reference target, the scenario's simulator);
- ``c``: the C target of firmware/ (``parc-target``, firmware/README.md), built by ``make firmware`` into
  build/firmware/parc-target, where that binary exists (the tests are skipped for it otherwise). It
  cannot read a scenario and simulates a rig of its own: it is given the scenario's period and length
  (``--period-ns``, ``--periods``) instead, and ``--until-bye`` becomes ``--periods 0``.

Both take the options of ``pneumatic-arc rig-target --help`` that a target of any make has: ``--listen
HOST:PORT`` (port 0: any; the first line on stdout says ``listening on udp://HOST:PORT``), ``--mode
lockstep|realtime``, ``--watchdog-ms MS`` (the longest it accepts), ``--max-pressure-pa PA``,
``--until-bye`` (WELCOME periods 0), ``--sessions N`` (0: until stopped), ``--session-timeout-s S``
and ``--stats FILE`` (JSON written when a session ends: the STATS counts by their names in
docs/rig_protocol.md, ``end`` 'finished' | 'stopped' | 'timeout', ``identity``, ``latency_p50_ms`` and
``latency_p99_ms``, ``watchdog_trip_at`` with each trip's ``period`` and ``reaction_ms``). What a target
counts outside a session (``bad_datagrams_outside_session``) is its own (N6): tests that compare it
ask :attr:`RigTarget.reference`.
"""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pneumatic_arc.experiment import scenario
from pneumatic_arc.rig.link.address import parse_address

ROOT = Path(__file__).resolve().parents[1]
C_TARGET = ROOT / 'build' / 'firmware' / 'parc-target'
KINDS = ('python', 'c')


@dataclass(frozen=True)
class RigTarget:
    """One kind of target, and how to start it."""

    kind: str

    @property
    def reference(self) -> bool:
        """The Python reference target, whose statistics file says more than the STATS counts."""
        return self.kind == 'python'

    def command(self, scenario_path: Path, *, mode: str, listen: str = '127.0.0.1:0', stats: Path | None = None,
                extra: Sequence[str] = ()) -> list[str]:
        """The command line that serves ``scenario_path``'s period and length on ``listen``."""
        common = ['--listen', listen, '--mode', mode, *(['--stats', str(stats)] if stats is not None else []), *extra]
        if self.kind == 'python':
            return [sys.executable, '-m', 'pneumatic_arc.cli', 'rig-target', str(scenario_path), *common]
        sc = scenario.load(scenario_path)
        periods = 0 if '--until-bye' in extra else sc.steps
        common = [a for a in common if a != '--until-bye']
        return [str(C_TARGET), '--period-ns', str(round(sc.period_s * 1e9)), '--periods', str(periods), *common]

    @contextmanager
    def start(self, scenario_path: Path, *, mode: str, stats: Path | None = None, listen: str = '127.0.0.1:0',
              wrapper: Sequence[str] = (), extra: Sequence[str] = ()) -> Iterator[tuple[Any, tuple[str, int]]]:
        """The target in its own process (behind ``wrapper``, e.g. ``ip netns exec HOST``), with the (host, port) it
        printed it listens on; killed on the way out if it still runs."""
        proc = subprocess.Popen([*wrapper, *self.command(scenario_path, mode=mode, listen=listen, stats=stats,
                                                         extra=extra)], stdout=subprocess.PIPE, text=True)
        try:
            assert proc.stdout is not None
            line = proc.stdout.readline()  # "...: listening on udp://HOST:PORT (...)"
            assert 'listening on ' in line, f'{self.kind} target: {line!r}'
            yield proc, parse_address(line.split('listening on ')[1].split()[0])
        finally:
            if proc.poll() is None:
                proc.kill()
            proc.wait(timeout=10)

"""A node process's real-time set-up and its statistics file (:class:`Runtime`)."""

from __future__ import annotations

import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from rclpy.node import Node

from pneumatic_arc import strict_json
from pneumatic_arc.nodes.parameters import declare
from pneumatic_arc.nodes.qos import READY_QOS, REALTIME_TOPIC
from pneumatic_arc.process import stop_with_parent
from pneumatic_arc.realtime import CpuMeter, RealtimeReport, RealtimeRequest, set_up
from pneumatic_arc.undeclared import SWITCH


class Runtime:
    """Every node's process-level parameters: its real-time set-up and where its statistics go.

    ``realtime_priority``, ``background``, ``lock_memory``, ``freeze_gc``, ``cpu_affinity``,
    ``timer_slack_ns`` (read-only) choose the set-up of :mod:`pneumatic_arc.realtime`; ``stop_with_parent``
    ends the process with the one that started it (:mod:`pneumatic_arc.process`); ``stats_file`` gets the
    node's statistics (CPU per period in steady state, what the set-up got, and what the node
    adds) as JSON at the end. ``ignore_undeclared_parameters`` (read-only) lets the node start with
    parameters it does not declare (:mod:`pneumatic_arc.undeclared`).
    """

    def __init__(self, node: Node) -> None:
        self.node = node
        priority = declare(node, 'realtime_priority', 0, 'SCHED_FIFO priority of the loop thread, 0: off')
        background = declare(node, 'background', False,
                             'SCHED_IDLE for every thread: only CPU time no other thread wants (a recorder)')
        lock = declare(node, 'lock_memory', False, 'mlockall the process (no page faults in the loop)')
        freeze = declare(node, 'freeze_gc', True, 'gc.freeze() after start-up and a high gen-0 threshold')
        cpus = declare(node, 'cpu_affinity', '', 'CPUs for the process, e.g. "1" or "0,1"; empty: all')
        slack = declare(node, 'timer_slack_ns', RealtimeRequest.timer_slack_ns,
                        'how late the kernel may end the loop thread\'s timed waits [ns]; 0: the system\'s (50 000)')
        self.stats_file = declare(node, 'stats_file', '', 'write this node\'s statistics (JSON) here at the end')
        if declare(node, 'stop_with_parent', False,
                   'stop (as on Ctrl-C) when the process that started this one ends, however it ends '
                   '(PR_SET_PDEATHSIG): what a launcher sets, so no node outlives its session'):
            stop_with_parent()
        declare(node, SWITCH, False, 'true: start even when given parameters no node of the process declares (each '
                'logged and ignored); false: such a parameter stops the node at start-up')
        try:
            wanted = tuple(int(c) for c in str(cpus).replace(' ', '').split(',') if c)
        except ValueError:
            msg = f'{node.get_name()}: cpu_affinity = {cpus!r} is not a comma-separated list of CPU numbers.'
            raise ValueError(msg) from None
        try:
            self.request = RealtimeRequest(priority=int(priority), lock_memory=bool(lock), freeze_gc=bool(freeze),
                                           cpus=wanted, background=bool(background), timer_slack_ns=int(slack))
        except ValueError as exc:
            raise ValueError(f'{node.get_name()}: {exc}') from None
        self.report: RealtimeReport | None = None
        self.cpu = CpuMeter()
        self.extra: Callable[[], dict[str, Any]] | None = None

    def apply(self) -> RealtimeReport:
        """Set the process up as asked (once, after start-up); a refusal is logged once, not fatal.
        What the process got goes out on the latched ``session/realtime`` (the recorder keeps it)."""
        from std_msgs.msg import String

        self.report = set_up(self.request)
        for what in self.report.refused:
            self.node.get_logger().warning(f'real-time set-up refused, carrying on without it: {what}')
        got = {'process': Path(sys.argv[0]).name, 'pid': os.getpid(), 'node': self.node.get_name(),
               **self.report.as_dict()}
        pub = self.node.create_publisher(String, REALTIME_TOPIC, READY_QOS)
        pub.publish(String(data=strict_json.dumps(got, default=str)))
        return self.report

    def values(self) -> dict[str, str]:
        """What the process got, for /diagnostics."""
        r = self.report
        if r is None:
            return {}
        return {'scheduler': f'{r.scheduler}' + (f' {r.priority}' if r.priority else ''),
                'memory_locked': str(r.memory_locked), 'gc_frozen': str(r.gc_frozen),
                'timer_slack_ns': str(r.timer_slack_ns),
                'cpu_ms_per_period': 'n/a' if self.cpu.ms_per_period is None else f'{self.cpu.ms_per_period:.3f}'}

    def write_stats(self) -> None:
        """The statistics file, if one was asked for."""
        if not self.stats_file:
            return
        stats: dict[str, Any] = {'node': self.node.get_name(), 'cpu_ms_per_period': self.cpu.ms_per_period,
                                 'cpu_periods': self.cpu.periods,
                                 'realtime': self.report.as_dict() if self.report else None}
        if self.extra is not None:
            stats.update(self.extra())
        Path(self.stats_file).write_text(strict_json.dumps(stats, indent=2, default=str) + '\n')



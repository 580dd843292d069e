"""A backend whose samples come on a driver's own thread (``notify``), as docs/rig_backends.md's
DAQ-card skeleton has it, behind a real PlantNode in this process: every sample is published
once and in order, and every command pair reaches the backend answering its own sample."""

from __future__ import annotations

import os
import threading
import time
from collections import deque
from pathlib import Path
from typing import Any

import pytest

from pneumatic_arc.experiment import domains
from pneumatic_arc.rig.bridge.backend import Backend, LinkSetup, Reading, TargetInfo

PERIODS = 300


class ThreadedBackend(Backend):
    """A stand-in for a card whose driver calls back on its own thread once a period."""

    def __init__(self) -> None:
        super().__init__()
        self.samples: deque[Reading] = deque()
        self.written: list[tuple[int, float, float, bool]] = []
        self.thread: threading.Thread | None = None
        self.on_driver_thread = 0

    def open(self, setup: LinkSetup) -> TargetInfo:
        return TargetInfo('threaded test card', setup.period_s, setup.watchdog_s, PERIODS, 0.0, 10.0, None)

    def start(self) -> None:
        self.thread = threading.Thread(target=self._driver, daemon=True)
        self.thread.start()

    def _driver(self) -> None:
        assert self.notify is not None
        for k in range(PERIODS):
            time.sleep(0.002)
            self.samples.append(Reading(k, k * 1_000_000, 2.0e5, 3.0e5 + k, 6.0e5, 0.01, 0.0))
            self.notify()
            self.on_driver_thread += 1
        self.finished = True
        self.notify()

    def read(self) -> Reading | None:
        return self.samples.popleft() if self.samples else None

    def write(self, index: int, valve_a_v: float, valve_b_v: float, *, safe: bool = False) -> None:
        self.written.append((index, valve_a_v, valve_b_v, safe))

    def close(self) -> None:
        if self.thread is not None and self.thread is not threading.current_thread():
            self.thread.join(timeout=5.0)


@pytest.mark.serial
def test_a_backend_that_notifies_from_its_own_thread(monkeypatch: pytest.MonkeyPatch) -> None:
    import rclpy
    from pneumatic_arc_msgs.msg import RigSample, ValveCommand

    from pneumatic_arc.nodes.loop import spin
    from pneumatic_arc.nodes.plant_node import PlantNode
    from pneumatic_arc.nodes.qos import BEST_EFFORT_SENSOR_QOS, COMMAND_QOS
    from pneumatic_arc.rig.bridge.session import Bridge

    monkeypatch.setitem(os.environ, 'ROS_DOMAIN_ID', str(domains.scratch()))
    monkeypatch.setitem(os.environ, 'ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    backend = ThreadedBackend()

    def configure(bridge: Bridge, notify: Any) -> None:
        bridge.info = backend.open(bridge.setup)
        bridge.steps = PERIODS
        backend.notify = notify
        bridge.backend = backend

    monkeypatch.setattr(Bridge, 'configure', configure)
    sc_path = Path(__file__).parents[1] / 'config/scenarios/sine_moving.yaml'
    # backend:=udp gives the node its command callbacks (a simulator's are taken at its deadline instead)
    rclpy.init(args=['--ros-args', '-p', f'scenario_file:={sc_path}', '-p', 'mode:=realtime', '-p', 'backend:=udp',
                     '-p', 'rig_address:=udp://127.0.0.1:9', '-p', 'sensor_qos:=best_effort'])
    try:
        plant = PlantNode()
        plant.start()  # configure and activate (autostart), as run_node does once the parameters are checked
        helper = rclpy.create_node('test_notify_graph')
        seen: list[int] = []
        pub_a = helper.create_publisher(ValveCommand, 'valve_a/command', COMMAND_QOS)
        pub_b = helper.create_publisher(ValveCommand, 'valve_b/command', COMMAND_QOS)

        def answer(msg: Any) -> None:
            seen.append(msg.header.stamp.sec * 1000 + msg.header.stamp.nanosec // 1_000_000)
            pub_a.publish(ValveCommand(header=msg.header, voltage_v=1.25))
            pub_b.publish(ValveCommand(header=msg.header, voltage_v=6.5))

        helper.create_subscription(RigSample, 'rig/sample', answer, BEST_EFFORT_SENSOR_QOS)
        end = time.monotonic() + 30.0
        spin([helper, plant], {'now': False}, lambda: plant.finished or time.monotonic() > end)
        assert plant.finished and plant.failure is None
        assert backend.on_driver_thread == PERIODS  # every sample came on the driver's thread
        assert seen == sorted(set(seen)) and len(seen) >= PERIODS - 10  # once each, in order (best effort)
        answers = [w for w in backend.written if not w[3]]
        assert len(answers) >= len(seen) - 10
        assert all(u_a == 1.25 and u_b == 6.5 for _, u_a, u_b, _ in answers)
        answered = [k for k, *_ in answers]
        assert answered == sorted(set(answered)) and set(answered) <= set(seen)  # each once, each a sample's own
        helper.destroy_node()
        plant.destroy_node()
    finally:
        rclpy.shutdown()

"""composed_session: every node of a session in one process, on one EventsExecutor.

Same nodes, same topics, same parameters (``--params-file`` sections per node, ``-p`` for all);
only the process boundary is gone, which makes lockstep sessions faster.
"""

from __future__ import annotations

import signal
import sys

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from pneumatic_arc.nodes.arc_node import ArcNode
from pneumatic_arc.nodes.kalman_node import KalmanNode
from pneumatic_arc.nodes.pid_node import PidNode
from pneumatic_arc.nodes.plant_node import PlantNode
from pneumatic_arc.nodes.recorder_node import RecorderNode
from pneumatic_arc.nodes.trajectory_node import TrajectoryNode


def main(args: list[str] | None = None) -> int:
    from rclpy.experimental import EventsExecutor

    argv = sys.argv if args is None else args
    rclpy.init(args=argv)
    controller = 'pid' if any(a == 'controller:=pid' for a in argv) else 'arc'
    stop = {'now': False}

    def on_signal(_sig: int, _frame: object) -> None:
        stop['now'] = True

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    nodes: list[Node] = []
    status = 0
    try:
        recorder = RecorderNode()
        nodes = [recorder, KalmanNode(), TrajectoryNode(), ArcNode() if controller == 'arc' else PidNode()]
        plant = PlantNode()
        nodes.append(plant)
        executor = EventsExecutor()
        for node in nodes:
            executor.add_node(node)
        while not stop['now'] and not recorder.finished:
            executor.spin_once(timeout_sec=0.1)
        recorder.close()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ValueError as exc:
        print(f'composed_session: error: {exc}', file=sys.stderr)
        status = 2
    finally:
        for node in nodes:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return status


if __name__ == '__main__':
    raise SystemExit(main())

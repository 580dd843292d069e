"""composed_session: every node of a session in one process, on one EventsExecutor.

Same nodes, same topics, same parameters (``--params-file`` sections per node, ``-p`` for all);
only the process boundary is gone, which makes sessions cheaper. A ``-p`` parameter (or a ``/**``
section's) reaches every node, so it is refused at start-up only when no node of the process
declares it; a node's own section must name parameters of that node (:mod:`pneumatic_arc.undeclared`).
The process is set up for real time once, as the plant node's parameters ask, and its statistics
go to the plant's ``stats_file`` (CPU per period is the whole process's). The per-period topics
between its nodes are handed over in the process (:mod:`pneumatic_arc.nodes.intra_process`), as
rclcpp's components do with ``use_intra_process_comms``; ``-p use_intra_process_comms:=false``
sends them through the middleware like a process a node. ``controller`` and ``motion_controller``
(names of :mod:`pneumatic_arc.control.registry`) choose the controller node of each valve.
"""

from __future__ import annotations

import sys
import time

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from plant_sim.param_spec import ParameterError
from pneumatic_arc.control import registry
from pneumatic_arc.nodes.controller_nodes import node_class
from pneumatic_arc.nodes.intra_process import IntraProcess
from pneumatic_arc.nodes.kalman_node import KalmanNode
from pneumatic_arc.nodes.loop import init, spin, start_error, stop_on_signals
from pneumatic_arc.nodes.parameters import check_declared, declare, names_of
from pneumatic_arc.nodes.plant_node import PlantNode
from pneumatic_arc.nodes.recorder_node import RecorderNode
from pneumatic_arc.nodes.trajectory_node import TrajectoryNode
from pneumatic_arc.rig.bridge.backend import RigError
from pneumatic_arc.undeclared import SWITCH, NodeNames


def _choices() -> tuple[str, str, bool, NodeNames]:
    """``controller``, ``motion_controller`` and ``use_intra_process_comms``, read as the nodes read
    their parameters (``-p``, a parameter file's ``/**`` section: what ``ros2 launch`` writes), and
    what the process's own node was given and declares (for :func:`check_declared`)."""
    probe = rclpy.create_node('composed_session')
    try:
        controller = declare(probe, 'controller', 'arc', f"valve B's controller: {' | '.join(registry.names('b'))}")
        motion = declare(probe, 'motion_controller', 'open_loop',
                         f"valve A's controller: {' | '.join(registry.names('a'))}")
        intra = declare(probe, 'use_intra_process_comms', True, 'the per-period topics handed over in the process')
        declare(probe, SWITCH, False, 'true: start even when given parameters no node of the process declares')
        names = names_of(probe)
    finally:
        probe.destroy_node()
    chosen: tuple[tuple[str, registry.Valve], ...] = ((str(controller), 'b'), (str(motion), 'a'))
    for name, valve in chosen:
        try:
            registry.spec(name, valve)
        except registry.ControllerError as exc:
            raise ValueError(f'composed_session: {exc}') from None
    return str(controller), str(motion), bool(intra), names


def main(args: list[str] | None = None) -> int:
    argv = sys.argv if args is None else args
    if init(argv):
        return 2
    stop = stop_on_signals()
    nodes: list[Node] = []
    status = 0
    try:
        controller, motion, intra_process, process_names = _choices()
        # the control chain's subscriptions first: a sample's deliveries are handled in that order, the
        # recorder's after the controllers'
        nodes = [KalmanNode(), TrajectoryNode(), node_class(motion, 'a')(), node_class(controller, 'b')()]
        recorder = RecorderNode()
        nodes.append(recorder)
        plant = PlantNode()
        nodes.append(plant)
        # every node's parameters come to every node here: each name must be one some node declares
        check_declared([process_names, *(names_of(n) for n in nodes)], 'composed_session', plant.get_logger())
        recorder.start()  # the bag, then the rig
        plant.start()
        # the bridge's deliveries before the recorder's: a period's commands reach the rig first
        intra = IntraProcess.wire([*nodes[:4], plant, recorder]) if intra_process else None
        if intra is not None:  # the session's statistics say how each wired topic went
            own = plant.runtime.extra
            plant.runtime.extra = lambda: {**(own() if own is not None else {}), 'intra_process': intra.report()}
        plant.runtime.apply()
        stop['spinning'] = True
        # the recorder ends itself at the last period's command; if that period never came (a real-time
        # rig whose last sample was lost) the session ends a second after the bridge did
        spin(nodes, stop, lambda: recorder.finished or plant.failure is not None
             or (plant.finished and time.monotonic() - plant.finished_at_s > 1.0), intra)
        if intra is not None:
            intra.drain(0)  # what is still queued reaches the recorder before it closes the bag
        recorder.close()
        plant.close()
        plant.runtime.write_stats()
        status = plant.exit_status
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ParameterError, ValueError, RigError) as exc:
        status = start_error(exc)
    finally:
        for node in nodes:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return status


if __name__ == '__main__':
    raise SystemExit(main())

"""One registry of controllers: what a session, a run, the recorder and the bag need of each.

A controller drives one valve: chamber B's pressure (``arc``, ``pid``) or valve A, which moves the
carriage (``open_loop``, or in closed loop ``motion_arc`` and its comparator ``motion_pid``). Each
entry names its parameter class (the one source of its defaults), its node and the parameter-file
section it reads, the state topic it publishes and that topic's bag columns, the run table's
columns its outputs fill, and the code of its compiled
step. Everything that chose by the string ``'arc'`` or ``'pid'`` asks here instead, and a session
picks one controller per valve.

The compiled step has one signature for every controller, :func:`step`: constants, state, the
least squares' arrays (a controller without them gets empty ones), the area map's grid, the
period's input vector (:mod:`pneumatic_arc.control.period_inputs`) and an output vector whose
slots the entry's ``outputs`` name. The in-process loop calls it for each valve without knowing
which controller is behind it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numba import njit

from pneumatic_arc.control import arc as arc_law
from pneumatic_arc.control import motion_arc, motion_pid, open_loop
from pneumatic_arc.control import period_inputs as pi
from pneumatic_arc.control import pid as pid_law
from pneumatic_arc.control.area_map import AreaMap
from pneumatic_arc.control.chamber_model import ChamberModel
from pneumatic_arc.control.flow_model import FlowModelParams

Valve = Literal['a', 'b']
CODE_ARC, CODE_PID, CODE_OPEN_LOOP, CODE_MOTION_ARC, CODE_MOTION_PID = 0, 1, 2, 3, 4
OPEN_LOOP = 'open_loop'
"""The name of valve A's open loop (the scenario's motion played forward, no position feedback)."""
N_OUTPUT_MAX = 32
"""Slots of the output vector the loop hands every step (the longest controller's output fits)."""
_EMPTY = np.zeros(1)
_EMPTY_GAMMA = np.zeros((1, 1))


@dataclass(frozen=True)
class ControlContext:
    """What every controller may be built from: the chamber model, the area map, the flow model, the
    period, and the motion reference's software end positions [m]."""

    chamber: ChamberModel
    area_map: AreaMap
    model: FlowModelParams
    period_s: float
    position_limits_m: tuple[float, float] = (-math.inf, math.inf)


@dataclass(frozen=True)
class ControllerSpec:
    """One controller (module docstring)."""

    name: str
    valve: Valve
    params: type
    """Its parameter dataclass."""
    node: str
    """The executable that runs it."""
    section: str
    """The section of a session's parameter file it reads (``<section>: ros__parameters:``)."""
    state_topic: str
    """Where its node publishes its state ('' for none)."""
    state_type: str
    """The pneumatic_arc_msgs type of that topic ('' for none)."""
    state_columns: tuple[tuple[str, str], ...]
    """(message field, run-table column) of the state topic: what the bag reader lays out."""
    outputs: tuple[str, ...]
    """The run-table column of each slot of its output vector ('' for a slot not recorded)."""
    code: int
    """Its branch of :func:`step`."""
    build: Callable[[Any, ControlContext], Any]
    """The core controller for parameters and a context."""
    state_slots: tuple[int, ...] = ()
    """The output slot of each value of one point of its state message, in the message's order (what its node
    batches; empty where the node writes its state itself)."""

    @property
    def columns(self) -> tuple[str, ...]:
        """The run-table columns its outputs fill, beyond the valve's command."""
        return tuple(c for c in self.outputs[1:] if c)

    @property
    def closed_loop_motion(self) -> bool:
        """A controller of valve A that tracks a position reference."""
        return self.valve == 'a' and self.code != CODE_OPEN_LOOP


_ARC_STATE = (('q_md_kg_per_s', 'q_md_kg_per_s'), ('q_mda_kg_per_s', 'q_mda_kg_per_s'),
              ('q_mds1_kg_per_s', 'q_mds1_kg_per_s'), ('q_mds2_kg_per_s', 'q_mds2_kg_per_s'),
              ('d_p0_hat_pa_per_s', 'd_p0_hat_pa_per_s'),
              ('cq_charging.0', 'cq_in_a0'), ('cq_charging.1', 'cq_in_a1'), ('cq_charging.2', 'cq_in_a2'),
              ('cq_discharging.0', 'cq_out_a0'), ('cq_discharging.1', 'cq_out_a1'),
              ('cq_discharging.2', 'cq_out_a2'))
_PID_STATE = (('p_term_v', 'pid_p_v'), ('i_term_v', 'pid_i_v'), ('d_term_v', 'pid_d_v'))
_MOTION = ('u_a_v', 'saturated_a', 'x_error_m')
_MOTION_ARC_OUTPUTS = (*_MOTION, 'force_desired_n', 'p_a_desired_pa', 'dp_a_desired_pa_per_s', 'sliding_m_per_s',
                       'mass_hat_kg', 'viscous_hat_ns_per_m', 'coulomb_hat_n', 'static_hat_n', 'load_hat_n',
                       'motion_complete', 'x_desired_clamped', '', '',
                       # chamber A's ARC (control/arc.py's outputs, from motion_arc.O_ARC on)
                       '', '', 'p_a_error_pa', 'q_md_a_kg_per_s', 'q_mda_a_kg_per_s', 'q_mds1_a_kg_per_s',
                       'q_mds2_a_kg_per_s', 'd_p0_hat_a_pa_per_s', 'cq_a_in_a0', 'cq_a_in_a1', 'cq_a_in_a2',
                       'cq_a_out_a0', 'cq_a_out_a1', 'cq_a_out_a2', '')
_MOTION_PID_OUTPUTS = (*_MOTION, 'motion_pid_p_v', 'motion_pid_i_v', 'motion_pid_d_v', 'motion_pid_a_v',
                       'motion_pid_ff_v', 'motion_complete', 'x_desired_clamped')
_MOTION_ARC_STATE = (('x_error_m', 'x_error_m'), ('force_desired_n', 'force_desired_n'),
                     ('p_a_desired_pa', 'p_a_desired_pa'), ('dp_a_desired_pa_per_s', 'dp_a_desired_pa_per_s'),
                     ('sliding_m_per_s', 'sliding_m_per_s'), ('mass_hat_kg', 'mass_hat_kg'),
                     ('viscous_hat_ns_per_m', 'viscous_hat_ns_per_m'), ('coulomb_hat_n', 'coulomb_hat_n'),
                     ('static_hat_n', 'static_hat_n'), ('load_hat_n', 'load_hat_n'), ('p_a_error_pa', 'p_a_error_pa'),
                     ('q_md_a_kg_per_s', 'q_md_a_kg_per_s'), ('d_p0_hat_a_pa_per_s', 'd_p0_hat_a_pa_per_s'),
                     ('cq_a_charging.0', 'cq_a_in_a0'), ('cq_a_charging.1', 'cq_a_in_a1'),
                     ('cq_a_charging.2', 'cq_a_in_a2'), ('cq_a_discharging.0', 'cq_a_out_a0'),
                     ('cq_a_discharging.1', 'cq_a_out_a1'), ('cq_a_discharging.2', 'cq_a_out_a2'),
                     ('voltage_v', ''), ('saturated', ''), ('motion_complete', 'motion_complete'),
                     ('reference_clamped', 'x_desired_clamped'))
"""MotionArcState's fields, in its order, and the run-table column each lands in ('' for one the command has)."""
_MOTION_PID_STATE = (('x_error_m', 'x_error_m'), ('p_term_v', 'motion_pid_p_v'), ('i_term_v', 'motion_pid_i_v'),
                     ('d_term_v', 'motion_pid_d_v'), ('a_term_v', 'motion_pid_a_v'),
                     ('feedforward_v', 'motion_pid_ff_v'), ('voltage_v', ''), ('saturated', ''),
                     ('motion_complete', 'motion_complete'), ('reference_clamped', 'x_desired_clamped'))


def _slots(outputs: tuple[str, ...], state: tuple[tuple[str, str], ...]) -> tuple[int, ...]:
    """The output slot of each field of a state message: its column's slot, the command's two for the rest."""
    command = {'voltage_v': 0, 'saturated': 1}
    return tuple(command[f] if not c else outputs.index(c) for f, c in state)

REGISTRY: dict[str, ControllerSpec] = {spec.name: spec for spec in (
    ControllerSpec('arc', 'b', arc_law.ArcParams, 'arc_node', 'arc_node', '/arc/state', 'ArcState', _ARC_STATE,
                   ('u_b_v', 'saturated', '', *(column for _, column in _ARC_STATE), ''), CODE_ARC,
                   lambda p, ctx: arc_law.ArcController(p, ctx.chamber, ctx.area_map, ctx.model, ctx.period_s)),
    ControllerSpec('pid', 'b', pid_law.PidParams, 'pid_node', 'pid_node', '/pid/state', 'PidState', _PID_STATE,
                   ('u_b_v', 'saturated', '', *(column for _, column in _PID_STATE)), CODE_PID,
                   lambda p, ctx: pid_law.PidController(p, ctx.period_s)),
    ControllerSpec(OPEN_LOOP, 'a', open_loop.OpenLoopParams, 'open_loop_node', 'open_loop_node', '', '', (),
                   ('u_a_v',), CODE_OPEN_LOOP,
                   lambda p, ctx: open_loop.OpenLoopController(p, ctx.chamber, ctx.area_map, ctx.model)),
    ControllerSpec('motion_arc', 'a', motion_arc.MotionArcParams, 'motion_arc_node', 'motion_arc_node',
                   '/motion_arc/state', 'MotionArcState', tuple(s for s in _MOTION_ARC_STATE if s[1]),
                   _MOTION_ARC_OUTPUTS, CODE_MOTION_ARC,
                   lambda p, ctx: motion_arc.MotionArcController(p, ctx.chamber, ctx.area_map, ctx.model, ctx.period_s,
                                                                 ctx.position_limits_m),
                   _slots(_MOTION_ARC_OUTPUTS, _MOTION_ARC_STATE)),
    ControllerSpec('motion_pid', 'a', motion_pid.MotionPidParams, 'motion_pid_node', 'motion_pid_node',
                   '/motion_pid/state', 'MotionPidState', tuple(s for s in _MOTION_PID_STATE if s[1]),
                   _MOTION_PID_OUTPUTS, CODE_MOTION_PID,
                   lambda p, ctx: motion_pid.MotionPidController(p, ctx.period_s, ctx.position_limits_m),
                   _slots(_MOTION_PID_OUTPUTS, _MOTION_PID_STATE)),
)}
"""Every controller, chamber B's first (the run table's columns follow this order)."""


class ControllerError(ValueError):
    """A controller name that is not in the registry, or not one for the valve it was asked for."""


def names(valve: Valve) -> tuple[str, ...]:
    """The controllers of ``valve``, in registry order."""
    return tuple(name for name, spec in REGISTRY.items() if spec.valve == valve)


def spec(name: str, valve: Valve | None = None) -> ControllerSpec:
    """The entry of ``name``; a :class:`ControllerError` in one sentence for a name that is not
    one (of ``valve``'s, where given)."""
    found = REGISTRY.get(name)
    if found is None or (valve is not None and found.valve != valve):
        known = names(valve) if valve is not None else tuple(REGISTRY)
        what = f"valve {valve.upper()}'s " if valve is not None else ''
        msg = f'{name!r} is not one of the {what}controllers ({", ".join(known)}).'
        raise ControllerError(msg)
    return found


def by_node(node: str) -> ControllerSpec | None:
    """The entry whose parameter-file section is ``node``, or None."""
    return next((s for s in REGISTRY.values() if s.section == node), None)


def state_topics() -> dict[str, str]:
    """Every controller's state topic and its message type (pneumatic_arc_msgs/msg/...)."""
    return {s.state_topic: f'pneumatic_arc_msgs/msg/{s.state_type}' for s in REGISTRY.values() if s.state_topic}


def arrays(controller: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                     np.ndarray]:
    """(constants, state, beta, Gamma, lower, upper, grid) of a core controller for :func:`step`:
    its own arrays, empty ones where it has none (a PID has no least squares and no map)."""
    rls = getattr(controller, 'rls', None)
    amap = getattr(controller, 'area_map', None)
    grid = amap.grid if amap is not None else np.zeros((3, 2))
    if rls is None:
        return controller.constants, controller.state, _EMPTY, _EMPTY_GAMMA, _EMPTY, _EMPTY, grid
    return controller.constants, controller.state, rls.beta, rls.gamma, rls.lower, rls.upper, grid


@njit(cache=True, error_model='numpy')
def step(code: int, c: np.ndarray, x: np.ndarray, beta: np.ndarray, gamma: np.ndarray, lower: np.ndarray,
         upper: np.ndarray, grid: np.ndarray, inp: np.ndarray, out: np.ndarray) -> None:
    """One period of the controller ``code`` on the inputs ``inp`` into ``out`` (module docstring)."""
    if code == CODE_ARC:
        arc_law.arc_step(c, x, beta, gamma, lower, upper, grid, inp[pi.P_B], inp[pi.P_S], inp[pi.X_M], inp[pi.V_M],
                         inp[pi.P_D], inp[pi.DP_FF], out)
    elif code == CODE_PID:
        pressure = inp[pi.P_B] if c[pid_law.P_USE_ESTIMATE] > 0.5 else inp[pi.P_B_M]
        pid_law.pid_step(c, x, pressure, inp[pi.P_D], out)
    elif code == CODE_OPEN_LOOP:
        open_loop.open_loop_step(c, grid, inp, out)
    elif code == CODE_MOTION_ARC:
        motion_arc.motion_arc_step(c, x, beta, gamma, lower, upper, grid, inp, out)
    elif code == CODE_MOTION_PID:
        motion_pid.motion_pid_step(c, x, inp, out)
    else:
        out[0] = math.nan


def output_columns(controller: ControllerSpec, columns: tuple[str, ...]) -> np.ndarray:
    """For each output slot, its column's index in ``columns`` (-1: not recorded)."""
    where = np.full(N_OUTPUT_MAX, -1, dtype=np.int64)
    for i, name in enumerate(controller.outputs):
        if name:
            where[i] = columns.index(name)
    return where

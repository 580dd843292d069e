"""The in-process closed loop compiled in one piece: plant, sensors, Kalman filters, motion, ARC or PID.

One call runs a stretch of control periods without returning to Python, in the order of
:mod:`pneumatic_arc.experiment.runner` (sample the sensors; update the Kalman filters; valve A's
open-loop command; valve B's command; integrate the plant over the period). It holds no model of
its own: every step is the compiled function the nodes and the interpreted loop call too
(:func:`plant_sim.plant.advance` and :func:`~plant_sim.plant.sample`,
:func:`pneumatic_arc.estimation.kalman.update_state`, :func:`pneumatic_arc.control.arc.arc_step`,
:func:`pneumatic_arc.control.pid.pid_step`, :func:`pneumatic_arc.experiment.motion.flow_command_v`).
The reference, its lead and the motion's kinematics are the compiled functions their classes
call; the sensor noise is drawn beforehand from the plant's generator in the order its samples
would draw it. So the table equals the interpreted loop's bit for bit (a test).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from plant_sim.plant import advance, chamber_temperatures_k, sample
from plant_sim.rig_model import PA, PB, PS, V, X
from pneumatic_arc.control import arc as arc_law
from pneumatic_arc.control import pid as pid_law
from pneumatic_arc.estimation.chamber_rate import chamber_b_rate
from pneumatic_arc.estimation.kalman import S_INNOVATION, S_P, update_state
from pneumatic_arc.experiment.motion import VENT_V, MotionPlan, active, flow_command_v, kinematics
from pneumatic_arc.experiment.trajectories import sample as reference_sample

COLUMNS = (
    'time_s', 'p_b_measured_pa', 'p_b_true_pa', 'p_b_estimate_pa', 'dp_b_estimate_pa_per_s', 'p_b_desired_pa',
    'dp_b_desired_pa_per_s', 'p_a_measured_pa', 'p_a_true_pa', 'p_s_measured_pa', 'p_s_true_pa',
    'p_s_estimate_pa', 'x_true_m', 'x_measured_m', 'v_true_m_per_s', 'v_measured_m_per_s', 'x_desired_m', 'u_a_v',
    'u_b_v',
    'saturated', 'temperature_b_k', 'innovation_b_pa',
    'q_md_kg_per_s', 'q_mda_kg_per_s', 'q_mds1_kg_per_s', 'q_mds2_kg_per_s', 'd_p0_hat_pa_per_s',
    'cq_in_a0', 'cq_in_a1', 'cq_in_a2', 'cq_out_a0', 'cq_out_a1', 'cq_out_a2',
    'pid_p_v', 'pid_i_v', 'pid_d_v',
)
"""The run table's columns, one row a control period."""
U_B = COLUMNS.index('u_b_v')
Q_MD = COLUMNS.index('q_md_kg_per_s')
PID_P = COLUMNS.index('pid_p_v')


@dataclass
class LoopState:
    """Everything the compiled loop reads and advances, as arrays (each owned by its object)."""

    plant_state: np.ndarray
    held_v: np.ndarray
    packed: np.ndarray
    segments: int
    hysteresis: bool
    hysteresis_v: float
    step_s: float
    steps: int
    exponential: bool
    sensors: np.ndarray
    first_sample: np.ndarray
    """What the sensors reported at period 0 (p_a, p_b, p_s, x, v), taken before the loop."""
    noise: np.ndarray
    """Five standard normal draws a sample from period 1 on, in the plant generator's order."""
    kalman_b: np.ndarray
    kalman_s: np.ndarray
    kalman_constants_b: np.ndarray
    kalman_constants_s: np.ndarray
    model_input: bool
    """Chamber B's filter is driven by the model's rate (:attr:`KalmanParams.model_input`)."""
    rate_constants: np.ndarray
    rate_grid: np.ndarray
    """The model's constants and the area map's grid (:mod:`pneumatic_arc.estimation.chamber_rate`)."""
    last_period: np.ndarray
    """What the model's rate at the next period needs of this one: valve B's voltage, x and x' measured."""
    reference_kind: int
    reference_constants: np.ndarray
    reference_times_s: np.ndarray
    reference_pressures_pa: np.ndarray
    lead_periods: int
    """ARC's feed-forward takes dp_bd/dt this many periods ahead (:meth:`ArcParams.lead_step`)."""
    motion: MotionPlan
    arc: bool
    controller_constants: np.ndarray
    controller_state: np.ndarray
    beta: np.ndarray
    gamma: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    grid: np.ndarray
    use_estimate: bool
    steps_total: int
    """Periods in the whole run (the lead stops at the last)."""


def run_periods(s: LoopState, table: np.ndarray, first: int, last: int, period_s: float) -> None:
    """Periods ``first`` to ``last - 1`` into the rows of ``table`` (NaN where a column does not apply)."""
    m = s.motion
    _periods(table, first, last, period_s,
             s.plant_state, s.held_v, s.packed, s.segments, s.hysteresis, s.hysteresis_v, s.step_s, s.steps,
             s.exponential, s.sensors, s.first_sample, s.noise,
             s.kalman_b, s.kalman_s, s.kalman_constants_b, s.kalman_constants_s,
             s.model_input, s.rate_constants, s.rate_grid, s.last_period,
             s.reference_kind, s.reference_constants, s.reference_times_s, s.reference_pressures_pa,
             s.lead_periods, s.steps_total,
             m.back_and_forth, m.interval, m.constants, m.grid, m.voltage_v,
             s.arc, s.controller_constants, s.controller_state, s.beta, s.gamma, s.lower, s.upper, s.grid,
             s.use_estimate)


@njit(cache=True, error_model='numpy')
def _periods(table: np.ndarray, first: int, last: int, period_s: float,
             y: np.ndarray, held: np.ndarray, packed: np.ndarray, segments: int, hysteresis: bool,
             hysteresis_v: float, step_s: float, steps: int, exponential: bool, sensors: np.ndarray,
             first_sample: np.ndarray, noise: np.ndarray,
             kal_b: np.ndarray, kal_s: np.ndarray, kc_b: np.ndarray, kc_s: np.ndarray,
             model_input: bool, rate_c: np.ndarray, rate_grid: np.ndarray, last_period: np.ndarray,
             ref_kind: int, ref_c: np.ndarray, ref_t: np.ndarray, ref_p: np.ndarray, lead: int, total: int,
             back_and_forth: bool, interval: np.ndarray, m_consts: np.ndarray, m_grid: np.ndarray,
             m_volts: np.ndarray,
             is_arc: bool, c: np.ndarray, x: np.ndarray, beta: np.ndarray, gamma: np.ndarray, lower: np.ndarray,
             upper: np.ndarray, grid: np.ndarray, use_estimate: bool) -> None:
    out = np.empty(arc_law.N_OUTPUT if is_arc else pid_law.N_OUTPUT)
    for k in range(first, last):
        t = k * period_s
        if k == 0:
            pa_m, pb_m, ps_m, x_m, v_m = first_sample[0], first_sample[1], first_sample[2], first_sample[3], \
                first_sample[4]
        else:
            j = 5 * (k - 1)
            pa_m, pb_m, ps_m, x_m, v_m = sample(y, sensors, noise[j], noise[j + 1], noise[j + 2], noise[j + 3],
                                                noise[j + 4])
        _, t_b = chamber_temperatures_k(y, packed)
        # the model's rate over the period that just ended, from the estimates at its start
        f = chamber_b_rate(rate_c, rate_grid, last_period[0], kal_b[S_P], kal_s[S_P], last_period[1],
                           last_period[2]) if model_input and k > 0 else 0.0
        p_b, dp_b = update_state(kal_b, kc_b, pb_m, f)
        p_s, _ = update_state(kal_s, kc_s, ps_m, 0.0)
        p_d, dp_d = reference_sample(ref_kind, ref_c, ref_t, ref_p, t)
        if back_and_forth:
            start, end, travel, x0 = interval[0], interval[1], interval[2], interval[3]
            x_d, v_d, a_d = kinematics(start, end, travel, x0, t)
            u_a = flow_command_v(m_consts, m_grid, pa_m, pb_m, p_s, x_m, v_d, a_d) if active(start, end, t) \
                else VENT_V
        else:
            x_d, u_a = math.nan, m_volts[k]
        row = table[k]
        row[0], row[1], row[2], row[3], row[4], row[5], row[6] = t, pb_m, y[PB], p_b, dp_b, p_d, dp_d
        row[7], row[8], row[9], row[10], row[11], row[12] = pa_m, y[PA], ps_m, y[PS], p_s, y[X]
        row[13], row[14], row[15], row[16], row[17] = x_m, y[V], v_m, x_d, u_a
        if is_arc:
            ahead = min(k + lead, total - 1)
            dp_ff = dp_d if ahead == k else reference_sample(ref_kind, ref_c, ref_t, ref_p, ahead * period_s)[1]
            arc_law.arc_step(c, x, beta, gamma, lower, upper, grid, p_b, p_s, x_m, v_m, p_d, dp_ff, out)
            u_b = out[arc_law.O_VOLTAGE]
            row[U_B], row[U_B + 1] = u_b, out[arc_law.O_SATURATED]
            for i in range(arc_law.O_Q_MD, arc_law.O_AREA):  # q_md .. the C_q triplets
                row[Q_MD + i - arc_law.O_Q_MD] = out[i]
        else:
            pid_law.pid_step(c, x, p_b if use_estimate else pb_m, p_d, out)
            u_b = out[pid_law.O_VOLTAGE]
            row[U_B], row[U_B + 1] = u_b, out[pid_law.O_SATURATED]
            row[PID_P], row[PID_P + 1], row[PID_P + 2] = out[pid_law.O_P], out[pid_law.O_I], out[pid_law.O_D]
        row[U_B + 2], row[U_B + 3] = t_b, kal_b[S_INNOVATION]
        last_period[0], last_period[1], last_period[2] = u_b, x_m, v_m
        advance(y, held, u_a, u_b, packed, segments, hysteresis, hysteresis_v, step_s, steps, exponential)


def empty_table(periods: int) -> np.ndarray:
    """A run table of ``periods`` rows, NaN throughout."""
    return np.full((periods, len(COLUMNS)), math.nan)

"""The in-process closed loop compiled in one piece: plant, sensors, Kalman filters, references, two controllers.

One call runs a stretch of control periods without returning to Python, in the order of
:mod:`pneumatic_arc.experiment.runner` (sample the sensors; update the Kalman filters; sample
both references; valve A's command; valve B's command; integrate the plant over the period). It
holds no model of its own: every step is the compiled function the nodes and the interpreted
loop call too (:func:`plant_sim.plant.advance` and :func:`~plant_sim.plant.sample`,
:func:`pneumatic_arc.estimation.kalman.update_state`, each valve's controller through
:func:`pneumatic_arc.control.registry.step`, which knows every controller: the loop does not).
The references are the compiled functions their classes call; the sensor noise is drawn
beforehand from the plant's generator in the order its samples would draw it. So the table
equals the interpreted loop's bit for bit (a test).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from plant_sim.plant import advance, chamber_temperatures_k, sample
from plant_sim.rig_model import PA, PB, PS, V, X
from pneumatic_arc.control import period_inputs as pi
from pneumatic_arc.control import registry
from pneumatic_arc.control.chamber_model import C_P_AMB
from pneumatic_arc.control.low_pass import weight as low_pass_weight
from pneumatic_arc.control.stiffness import filtered_difference, stiffness_reference
from pneumatic_arc.estimation import carriage_kalman as ck
from pneumatic_arc.estimation.chamber_rate import chamber_a_rate, chamber_b_rate
from pneumatic_arc.estimation.kalman import S_INNOVATION, S_P, update_state
from pneumatic_arc.experiment import motion as motion_reference
from pneumatic_arc.experiment.trajectories import KIND_STIFFNESS
from pneumatic_arc.experiment.trajectories import sample as reference_sample

BASE_COLUMNS = (
    'time_s', 'p_b_measured_pa', 'p_b_true_pa', 'p_b_estimate_pa', 'dp_b_estimate_pa_per_s', 'p_b_desired_pa',
    'dp_b_desired_pa_per_s', 'p_a_measured_pa', 'p_a_true_pa', 'p_s_measured_pa', 'p_s_true_pa',
    'p_s_estimate_pa', 'x_true_m', 'x_measured_m', 'v_true_m_per_s', 'v_measured_m_per_s', 'x_desired_m', 'u_a_v',
    'u_b_v', 'saturated', 'temperature_b_k', 'innovation_b_pa',
    'p_a_estimate_pa', 'dp_a_estimate_pa_per_s', 'x_estimate_m', 'v_estimate_m_per_s', 'a_estimate_m_per_s2',
    'stiffness_desired_n_per_m',
)
"""What every run has, whichever controllers drive the valves."""
COLUMNS = BASE_COLUMNS + tuple(dict.fromkeys(
    c for spec in registry.REGISTRY.values() for c in spec.columns if c not in BASE_COLUMNS))
"""The run table's columns, one row a control period: the base, then each controller's (registry order)."""
TEMPERATURE_B = COLUMNS.index('temperature_b_k')
P_A_ESTIMATE = COLUMNS.index('p_a_estimate_pa')


@dataclass
class ValveLoop:
    """One valve's controller for the compiled loop: its registry code, its arrays, where its outputs go."""

    code: int
    constants: np.ndarray
    state: np.ndarray
    beta: np.ndarray
    gamma: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    grid: np.ndarray
    columns: np.ndarray
    """The table column of each output slot (-1: not recorded; :func:`registry.output_columns`)."""


def valve_loop(spec: registry.ControllerSpec, controller: object) -> ValveLoop:
    """The compiled loop's view of a core controller built from ``spec``."""
    return ValveLoop(spec.code, *registry.arrays(controller), registry.output_columns(spec, COLUMNS))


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
    kalman_a: np.ndarray
    kalman_constants_a: np.ndarray
    model_input_a: bool
    """Chamber A's filter, driven by the model's rate where :attr:`KalmanParams.chamber_a_model_input` says so."""
    carriage: np.ndarray
    carriage_constants: np.ndarray
    """The carriage's filter (:mod:`pneumatic_arc.estimation.carriage_kalman`)."""
    rate_constants: np.ndarray
    rate_grid: np.ndarray
    """The model's constants and the area map's grid (:mod:`pneumatic_arc.estimation.chamber_rate`; the
    stiffness reference reads its geometry from the same constants)."""
    last_period: np.ndarray
    """What the model's rates at the next period need of this one: valve B's voltage, x and x' measured,
    valve A's voltage."""
    reference_kind: int
    reference_constants: np.ndarray
    reference_times_s: np.ndarray
    reference_pressures_pa: np.ndarray
    reference_state: np.ndarray
    """What a reference worked out from the estimates keeps (a stiffness: its low-passed pressure difference)."""
    lead_periods: int
    """Valve B's feed-forward takes dp_bd/dt this many periods ahead (the controller's ``lead_step``)."""
    motion: motion_reference.MotionReference
    motion_voltages: np.ndarray
    """A voltage table's value at each period (NaN throughout for every other motion)."""
    valve_a: ValveLoop
    valve_b: ValveLoop
    steps_total: int
    """Periods in the whole run (the lead stops at the last)."""


def run_periods(s: LoopState, table: np.ndarray, first: int, last: int, period_s: float) -> None:
    """Periods ``first`` to ``last - 1`` into the rows of ``table`` (NaN where a column does not apply)."""
    m, a, b = s.motion, s.valve_a, s.valve_b
    _periods(table, first, last, period_s,
             s.plant_state, s.held_v, s.packed, s.segments, s.hysteresis, s.hysteresis_v, s.step_s, s.steps,
             s.exponential, s.sensors, s.first_sample, s.noise,
             s.kalman_b, s.kalman_s, s.kalman_constants_b, s.kalman_constants_s,
             s.model_input, s.kalman_a, s.kalman_constants_a, s.model_input_a, s.carriage, s.carriage_constants,
             s.rate_constants, s.rate_grid, s.last_period,
             s.reference_kind, s.reference_constants, s.reference_times_s, s.reference_pressures_pa,
             s.reference_state, s.lead_periods, s.steps_total, m.kind, m.constants, m.times_s, m.values,
             s.motion_voltages,
             a.code, a.constants, a.state, a.beta, a.gamma, a.lower, a.upper, a.grid, a.columns,
             b.code, b.constants, b.state, b.beta, b.gamma, b.lower, b.upper, b.grid, b.columns)


@njit(cache=True, error_model='numpy')
def _write(row: np.ndarray, out: np.ndarray, columns: np.ndarray) -> None:
    """A controller's outputs into their columns of the period's row."""
    for i in range(columns.shape[0]):
        j = columns[i]
        if j >= 0:
            row[j] = out[i]


@njit(cache=True, error_model='numpy')
def _periods(table: np.ndarray, first: int, last: int, period_s: float,
             y: np.ndarray, held: np.ndarray, packed: np.ndarray, segments: int, hysteresis: bool,
             hysteresis_v: float, step_s: float, steps: int, exponential: bool, sensors: np.ndarray,
             first_sample: np.ndarray, noise: np.ndarray,
             kal_b: np.ndarray, kal_s: np.ndarray, kc_b: np.ndarray, kc_s: np.ndarray,
             model_input: bool, kal_a: np.ndarray, kc_a: np.ndarray, model_input_a: bool, carriage: np.ndarray,
             carriage_c: np.ndarray, rate_c: np.ndarray, rate_grid: np.ndarray, last_period: np.ndarray,
             ref_kind: int, ref_c: np.ndarray, ref_t: np.ndarray, ref_p: np.ndarray, ref_state: np.ndarray,
             lead: int, total: int,
             m_kind: int, m_c: np.ndarray, m_t: np.ndarray, m_v: np.ndarray, m_volts: np.ndarray,
             a_code: int, a_c: np.ndarray, a_x: np.ndarray, a_beta: np.ndarray, a_gamma: np.ndarray,
             a_lower: np.ndarray, a_upper: np.ndarray, a_grid: np.ndarray, a_columns: np.ndarray,
             b_code: int, b_c: np.ndarray, b_x: np.ndarray, b_beta: np.ndarray, b_gamma: np.ndarray,
             b_lower: np.ndarray, b_upper: np.ndarray, b_grid: np.ndarray, b_columns: np.ndarray) -> None:
    inp = np.full(pi.N_INPUTS, math.nan)
    out_a = np.empty(registry.N_OUTPUT_MAX)
    out_b = np.empty(registry.N_OUTPUT_MAX)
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
        f_a = chamber_a_rate(rate_c, rate_grid, last_period[3], kal_a[S_P], kal_s[S_P], last_period[1],
                             last_period[2]) if model_input_a and k > 0 else 0.0
        p_b, dp_b = update_state(kal_b, kc_b, pb_m, f)
        p_s, _ = update_state(kal_s, kc_s, ps_m, 0.0)
        p_a, dp_a = update_state(kal_a, kc_a, pa_m, f_a)
        ck.update_carriage(carriage, carriage_c, x_m, v_m)
        p_d, dp_d = reference_sample(ref_kind, ref_c, ref_t, ref_p, t)
        ahead = min(k + lead, total - 1)
        dp_ff = dp_d if ahead == k else reference_sample(ref_kind, ref_c, ref_t, ref_p, ahead * period_s)[1]
        k_d = math.nan
        if ref_kind == KIND_STIFFNESS:  # the pressure that gives the stiffness k_d from this period's estimates
            k_d, dk_d, dk_ff = p_d, dp_d, dp_ff
            lowest = 0.5 * rate_c[C_P_AMB]
            d, dd = filtered_difference(ref_state, p_a - p_b, low_pass_weight(ref_c[5], period_s), period_s)
            p_d, dp_d = stiffness_reference(ref_c[4], rate_c, k_d, dk_d, d, dd, carriage[ck.S_X], carriage[ck.S_V],
                                            lowest, p_s)
            dp_ff = dp_d if ahead == k else stiffness_reference(ref_c[4], rate_c, k_d, dk_ff, d, dd,
                                                                carriage[ck.S_X], carriage[ck.S_V], lowest, p_s)[1]
        x_d, v_d, a_d, j_d, active = motion_reference.sample(m_kind, m_c, m_t, m_v, t)
        inp[pi.P_A_M], inp[pi.P_B_M], inp[pi.P_S_M], inp[pi.X_M], inp[pi.V_M] = pa_m, pb_m, ps_m, x_m, v_m
        inp[pi.P_B], inp[pi.DP_B], inp[pi.P_S], inp[pi.P_A], inp[pi.DP_A] = p_b, dp_b, p_s, p_a, dp_a
        inp[pi.X], inp[pi.V], inp[pi.A] = carriage[ck.S_X], carriage[ck.S_V], carriage[ck.S_A]
        inp[pi.P_D], inp[pi.DP_D], inp[pi.DP_FF] = p_d, dp_d, dp_ff
        inp[pi.X_D], inp[pi.V_D], inp[pi.A_D], inp[pi.J_D] = x_d, v_d, a_d, j_d
        inp[pi.U_A_D], inp[pi.MOTION_ACTIVE] = m_volts[k], 1.0 if active else 0.0
        row = table[k]
        row[0], row[1], row[2], row[3], row[4], row[5], row[6] = t, pb_m, y[PB], p_b, dp_b, p_d, dp_d
        row[7], row[8], row[9], row[10], row[11], row[12] = pa_m, y[PA], ps_m, y[PS], p_s, y[X]
        row[13], row[14], row[15], row[16] = x_m, y[V], v_m, x_d
        registry.step(a_code, a_c, a_x, a_beta, a_gamma, a_lower, a_upper, a_grid, inp, out_a)
        registry.step(b_code, b_c, b_x, b_beta, b_gamma, b_lower, b_upper, b_grid, inp, out_b)
        _write(row, out_a, a_columns)
        _write(row, out_b, b_columns)
        u_a, u_b = out_a[0], out_b[0]
        row[TEMPERATURE_B], row[TEMPERATURE_B + 1] = t_b, kal_b[S_INNOVATION]
        row[P_A_ESTIMATE], row[P_A_ESTIMATE + 1] = p_a, dp_a
        row[P_A_ESTIMATE + 2], row[P_A_ESTIMATE + 3], row[P_A_ESTIMATE + 4] = inp[pi.X], inp[pi.V], inp[pi.A]
        row[P_A_ESTIMATE + 5] = k_d
        last_period[0], last_period[1], last_period[2], last_period[3] = u_b, x_m, v_m, u_a
        advance(y, held, u_a, u_b, packed, segments, hysteresis, hysteresis_v, step_s, steps, exponential)


def empty_table(periods: int) -> np.ndarray:
    """A run table of ``periods`` rows, NaN throughout."""
    return np.full((periods, len(COLUMNS)), math.nan)

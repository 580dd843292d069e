"""`python bench/loop_budget.py [SCENARIO] [--motion NAME]`: where a period of the in-process loop goes.

Runs the scenario once in process (valve B on ARC, valve A on ``--motion``) and then each stage of
the compiled loop alone, in a compiled loop of its own over the run's 10 000 periods, on what the
run recorded: the plant on the commands it got, chamber B's, the supply's and chamber A's filters
and the carriage's on the readings, and each valve's controller on the period's inputs rebuilt from
the table. Every stage is the compiled function the loop calls (nothing is copied), so the
figures are its cost, against the whole loop's (``RunResult.wall_time_s``), each the best of
``--repeat`` (the run least disturbed by other processes). The rest (sampling, references,
writing the table) is the difference.
"""

from __future__ import annotations

import argparse
import functools
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from numba import njit

from plant_sim.plant import Plant, advance
from pneumatic_arc.control import period_inputs as pi
from pneumatic_arc.control import registry
from pneumatic_arc.control.area_map import AreaMap
from pneumatic_arc.control.chamber_model import ChamberModel
from pneumatic_arc.estimation import carriage_kalman as ck
from pneumatic_arc.estimation.kalman import PressureKalman, update_state
from pneumatic_arc.experiment import config, runner, scenario
from pneumatic_arc.experiment.motion import make_motion

ROOT = Path(__file__).resolve().parents[1]
COLUMNS = {pi.P_A_M: 'p_a_measured_pa', pi.P_B_M: 'p_b_measured_pa', pi.P_S_M: 'p_s_measured_pa',
           pi.X_M: 'x_measured_m', pi.V_M: 'v_measured_m_per_s', pi.P_B: 'p_b_estimate_pa',
           pi.DP_B: 'dp_b_estimate_pa_per_s', pi.P_S: 'p_s_estimate_pa', pi.P_A: 'p_a_estimate_pa',
           pi.DP_A: 'dp_a_estimate_pa_per_s', pi.X: 'x_estimate_m', pi.V: 'v_estimate_m_per_s',
           pi.A: 'a_estimate_m_per_s2', pi.P_D: 'p_b_desired_pa', pi.DP_D: 'dp_b_desired_pa_per_s',
           pi.DP_FF: 'dp_b_desired_pa_per_s'}


@njit(cache=True)
def _plant(y: np.ndarray, held: np.ndarray, u_a: np.ndarray, u_b: np.ndarray, packed: np.ndarray, segments: int,
           hysteresis: bool, hysteresis_v: float, step_s: float, steps: int, exponential: bool) -> None:
    for k in range(u_a.shape[0]):
        advance(y, held, u_a[k], u_b[k], packed, segments, hysteresis, hysteresis_v, step_s, steps, exponential)


@njit(cache=True)
def _pressure_filters(states: np.ndarray, constants: np.ndarray, readings: np.ndarray) -> None:
    for k in range(readings.shape[0]):
        for i in range(3):
            update_state(states[i], constants[i], readings[k, i], 0.0)


@njit(cache=True)
def _carriage(state: np.ndarray, constants: np.ndarray, x: np.ndarray, v: np.ndarray) -> None:
    for k in range(x.shape[0]):
        ck.update_carriage(state, constants, x[k], v[k])


@njit(cache=True)
def _controller(code: int, c: np.ndarray, x: np.ndarray, beta: np.ndarray, gamma: np.ndarray, lower: np.ndarray,
                upper: np.ndarray, grid: np.ndarray, inputs: np.ndarray) -> None:
    out = np.empty(registry.N_OUTPUT_MAX)
    for k in range(inputs.shape[0]):
        registry.step(code, c, x, beta, gamma, lower, upper, grid, inputs[k], out)


def _best(repeat: int, fresh: Callable[[], tuple[Callable[..., None], tuple[object, ...]]]) -> float:
    """Best wall time [s] of ``repeat`` calls, each on fresh state (``fresh()`` -> function, arguments)."""
    fn, args = fresh()
    fn(*args)  # compiled (or loaded from the cache) before the clock
    times = []
    for _ in range(repeat):
        fn, args = fresh()
        started = time.perf_counter()
        fn(*args)
        times.append(time.perf_counter() - started)
    return min(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('scenario', nargs='?', default=str(ROOT / 'config' / 'scenarios' / 'motion_sine.yaml'))
    ap.add_argument('--motion', default='motion_arc', choices=registry.names('a'))
    ap.add_argument('--repeat', type=int, default=7)
    args = ap.parse_args()
    sc = scenario.load(args.scenario)
    cfg = config.load_session('arc', args.motion)
    d = runner.run(sc, 'arc', motion=args.motion).data
    n, period = sc.steps, sc.period_s
    loop = min(runner.run(sc, 'arc', motion=args.motion).wall_time_s for _ in range(args.repeat))
    rows: dict[str, float] = {}

    def plant_run() -> tuple[Callable[..., None], tuple[object, ...]]:
        plant, p = Plant(sc.plant, seed=sc.seed, initial_pressure_b_pa=float(d['p_b_true_pa'][0])), sc.plant
        steps = plant.steps_for(period)
        return _plant, (plant.state, plant.held, d['u_a_v'], d['u_b_v'], plant.packed, plant.segments,
                        p.valve_hysteresis_enabled, p.valve_hysteresis_v, period / steps, steps,
                        p.integrator == 'exponential')

    rows['plant (integration, 5 steps a period)'] = _best(args.repeat, plant_run)
    k = cfg.kalman
    readings = np.ascontiguousarray(np.stack([d['p_b_measured_pa'], d['p_s_measured_pa'], d['p_a_measured_pa']], 1))

    def filters() -> tuple[Callable[..., None], tuple[object, ...]]:
        kf = [PressureKalman(period, p, float(readings[0, i])) for i, p in enumerate((k, k, k.chamber_a()))]
        return _pressure_filters, (np.stack([f.state for f in kf]), np.stack([f.constants for f in kf]), readings)

    rows["chamber B's, the supply's, chamber A's filters"] = _best(args.repeat, filters)
    rows["the carriage's filter"] = _best(args.repeat, lambda: (_carriage, (
        ck.initial_state(float(d['x_measured_m'][0]), 0.0),
        ck.constants(period, k.position_noise_m, k.velocity_noise_m_per_s, k.jerk_noise_m_per_s3),
        d['x_measured_m'], d['v_measured_m_per_s'])))
    inputs = _inputs(d, sc, n)
    for name, valve in ((args.motion, 'a'), ('arc', 'b')):
        rows[f"valve {valve.upper()}'s controller ({name})"] = _best(args.repeat,
                                                                     functools.partial(_built, name, sc, cfg, inputs))
    print(f'{sc.name}, valve B on arc, valve A on {args.motion}: best of {args.repeat}, time a period')
    print('| stage | us a period | share |')
    print('|---|---|---|')
    for what, seconds in rows.items():
        print(f'| {what} | {1e6 * seconds / n:.2f} | {seconds / loop:.0%} |')
    rest = loop - sum(rows.values())
    print(f'| the rest (sampling, references, inputs, the table) | {1e6 * rest / n:.2f} | {rest / loop:.0%} |')
    print(f'| the whole loop | {1e6 * loop / n:.2f} ({period * n / loop:.0f}x real time) | 100% |')


def _inputs(d: dict[str, np.ndarray], sc: scenario.Scenario, n: int) -> np.ndarray:
    """Each period's input vector as the run had it (the motion reference sampled again)."""
    inputs = np.full((n, pi.N_INPUTS), np.nan)
    for slot, column in COLUMNS.items():
        inputs[:, slot] = d[column]
    motion = make_motion(sc)
    desired = motion.desired_motion(0, n, sc.period_s)
    for i, slot in enumerate((pi.X_D, pi.V_D, pi.A_D, pi.J_D)):
        inputs[:, slot] = desired[i]
    inputs[:, pi.U_A_D] = motion.voltages(np.arange(n) * sc.period_s)
    inputs[:, pi.MOTION_ACTIVE] = 1.0
    return inputs


def _built(name: str, sc: scenario.Scenario, cfg: config.ControllerConfig,
           inputs: np.ndarray) -> tuple[Callable[..., None], tuple[object, ...]]:
    """A fresh core controller ``name`` and its compiled loop's arguments."""
    spec = registry.spec(name)
    amap = AreaMap.load(config.DEFAULT_AREA_MAP)
    context = registry.ControlContext(ChamberModel.from_plant(sc.plant), amap, config.flow_model(),
                                      sc.period_s, make_motion(sc).limits_m)
    controller = spec.build(cfg.controller(name), context)
    return _controller, (spec.code, *registry.arrays(controller), inputs)


if __name__ == '__main__':
    main()

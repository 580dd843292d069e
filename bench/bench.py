"""`make bench`: speed of the in-process loop and per-step costs, as ratios in one process.

Prints: the sine reference scenario with ARC and PID as multiples of real time, the compiled
closed loop against the same loop interpreted (its steps compiled) and against the same code with
numba switched off (NUMBA_DISABLE_JIT, a child process, over 0.3 s), with RK4 as the plant's
integrator, and the first-run compile time (a child with an empty cache); the same closed loop
with the plant integrated by scipy's solve_ivp between control steps (over the first 0.5 s, a
baseline in this process); and per-step costs of ARC, the Kalman filter (written out, and
filterpy's KalmanFilter for comparison), PID and one plant period with either integrator. Then
what a message costs between two processes (bench/message_costs.py) and the floor it puts under a
period of the graph, and the sessions through the graph (lockstep, real time, over UDP).
"""

from __future__ import annotations

import dataclasses
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from filterpy.kalman import KalmanFilter
from scipy.integrate import solve_ivp

from plant_sim import Plant, PlantParams
from plant_sim.integrators import steps_per_period
from pneumatic_arc.control.arc import ArcController
from pneumatic_arc.control.area_map import AreaMap
from pneumatic_arc.control.chamber_model import ChamberModel
from pneumatic_arc.control.flow_model import FlowModelParams
from pneumatic_arc.control.pid import PidController
from pneumatic_arc.estimation.kalman import PressureKalman, model_matrices
from pneumatic_arc.experiment import config as config_file
from pneumatic_arc.experiment import runner, scenario

ROOT = Path(__file__).resolve().parents[1]


class SolveIvpPlant(Plant):
    """The same rig, integrated by solve_ivp (LSODA, rtol 1e-6) over each control period."""

    def step(self, command_a_v: float, command_b_v: float, period_s: float) -> None:
        p = self.params
        ua = min(max(command_a_v, 0.0), 10.0)
        ub = min(max(command_b_v, 0.0), 10.0)
        if p.valve_hysteresis_enabled:
            from plant_sim.valve import backlash
            self.held[0] = ua = backlash(self.held[0], ua, p.valve_hysteresis_v)
            self.held[1] = ub = backlash(self.held[1], ub, p.valve_hysteresis_v)
        sol = solve_ivp(self.rhs(ua, ub), (0.0, period_s), self.state, method='LSODA', rtol=1e-6, atol=1e-9)
        self.state[:] = sol.y[:, -1]
        self.time_s += period_s


def per_call_us(fn: Callable[[], object], repeat: int) -> float:
    fn()
    start = time.perf_counter()
    for _ in range(repeat):
        fn()
    return (time.perf_counter() - start) / repeat * 1e6


CHILD = """
import json, sys, time
from pathlib import Path
from pneumatic_arc.experiment import runner, scenario
import dataclasses
sc = scenario.load(Path(sys.argv[1]))
sc = dataclasses.replace(sc, duration_s=float(sys.argv[2]))
started = time.perf_counter()
r = runner.run(sc, 'arc')
print(json.dumps({'speed': r.sim_time_s / r.wall_time_s, 'total_s': time.perf_counter() - started}))
"""


def child_run(sc: scenario.Scenario, duration_s: float, env: dict[str, str]) -> dict[str, float]:
    """ARC on ``sc`` for ``duration_s`` in a fresh interpreter with ``env`` added."""
    import json
    import os
    import subprocess

    out = subprocess.run([sys.executable, '-c', CHILD, str(sc.path), str(duration_s)], check=True,
                         capture_output=True, text=True, env={**os.environ, **env}, timeout=900)
    result: dict[str, float] = json.loads(out.stdout.strip().splitlines()[-1])
    return result


def best_of_three(sc: scenario.Scenario, kind: str, **options: object) -> tuple[float, list[float]]:
    """Speed (simulated over wall time) of the best of three runs, and the three wall times: this
    machine's neighbours steal CPU time in bursts, so the best run is the code's speed."""
    cfg = config_file.load(config_file.session_file(kind))
    walls = [runner.run(sc, kind, config=cfg, **options).wall_time_s for _ in range(3)]  # type: ignore[arg-type]
    return sc.duration_s / min(walls), walls


def main() -> None:
    sine = scenario.load(ROOT / 'config' / 'scenarios' / 'sine_moving.yaml')
    cfg = config_file.load(config_file.session_file('arc'))
    with tempfile.TemporaryDirectory() as cold:
        compile_s = child_run(sine, 0.05, {'NUMBA_CACHE_DIR': cold})['total_s']
    runner.run(dataclasses.replace(sine, duration_s=0.05), 'arc', config=cfg)  # compile and warm up
    runner.run(dataclasses.replace(sine, duration_s=0.05), 'pid')
    print('in-process loop, sine_moving (10 s simulated at 1 kHz), best of 3:')
    speeds = {}
    for kind in ('arc', 'pid'):
        speeds[kind], walls = best_of_three(sine, kind)
        print(f'  {kind.upper():<4} {speeds[kind]:6.1f}x real time, compiled loop ({min(walls):.3f} s wall; '
              f'slowest {max(walls):.3f} s)')
    motion_sine = scenario.load(ROOT / 'config' / 'scenarios' / 'motion_sine.yaml')
    for motion in ('motion_arc', 'motion_pid'):
        motion_cfg = config_file.load_session('arc', motion)
        motion_walls = [runner.run(motion_sine, 'arc', config=motion_cfg, motion=motion).wall_time_s for _ in range(4)]
        speed = motion_sine.duration_s / min(motion_walls[1:])  # the first run loads the compiled loop
        print(f'  ARC + {motion} on motion_sine (closed-loop motion): {speed:6.1f}x real time, compiled loop')
    interpreted, _ = best_of_three(sine, 'arc', compiled=False)
    rk4_sine = dataclasses.replace(sine, plant=dataclasses.replace(sine.plant, integrator='rk4'))
    rk4, _ = best_of_three(rk4_sine, 'arc')
    rk4_interpreted, _ = best_of_three(rk4_sine, 'arc', compiled=False)
    uncompiled = child_run(sine, 0.3, {'NUMBA_DISABLE_JIT': '1'})['speed']
    print(f'  ARC, the same loop interpreted (each step compiled): {interpreted:6.1f}x real time; compiled '
          f'{speeds["arc"] / interpreted:.1f}x faster')
    print(f'  ARC, the same code with numba off (NUMBA_DISABLE_JIT=1, over 0.3 s): {uncompiled:6.2f}x real time; '
          f'compiled {speeds["arc"] / uncompiled:.0f}x faster')
    print(f'  ARC with RK4 as the plant integrator: compiled {rk4:6.1f}x, interpreted {rk4_interpreted:6.1f}x '
          f'real time; the exponential integrator {speeds["arc"] / rk4:.2f}x faster compiled')
    print(f'  first run with an empty compile cache (a new clone): {compile_s:.1f} s for a 0.05 s run')
    short = dataclasses.replace(sine, duration_s=0.5)
    ivp = runner.run(short, 'arc', config=cfg, plant_factory=SolveIvpPlant)
    ivp_speed = ivp.sim_time_s / ivp.wall_time_s
    print(f'  ARC with solve_ivp (LSODA) between control steps: {ivp_speed:.2f}x real time over 0.5 s; '
          f'the compiled loop is {speeds["arc"] / ivp_speed:.0f}x faster')

    amap = AreaMap.load(config_file.DEFAULT_AREA_MAP)
    chamber = ChamberModel.from_plant(PlantParams())
    arc = ArcController(cfg.arc, chamber, amap, FlowModelParams(), 1e-3)
    pid = PidController(cfg.pid, 1e-3)
    kal = PressureKalman(1e-3, cfg.kalman, 3e5)
    rng = np.random.default_rng(0)
    noise = rng.standard_normal(100000) * 500.0
    counter = iter(range(10**9))
    kf = KalmanFilter(dim_x=2, dim_z=1)
    a, bqb, c, r = model_matrices(1e-3, cfg.kalman)
    kf.F, kf.Q, kf.H, kf.R = a, bqb, c, r
    kf.x = np.array([[3e5], [0.0]])

    def filterpy_step() -> None:
        kf.predict()
        kf.update(3e5 + noise[next(counter) % 100000])

    plant = Plant(PlantParams(), seed=0, initial_pressure_b_pa=3e5)
    rk4_plant = Plant(PlantParams(integrator='rk4'), seed=0, initial_pressure_b_pa=3e5)
    steps = steps_per_period(PlantParams(), 1e-3)
    rk4_steps = steps_per_period(PlantParams(integrator='rk4'), 1e-3)
    costs = {
        'ARC step (Eq. 8-22 and Step 3)': per_call_us(lambda: arc.step(3.01e5, 5.5e5, 0.1, 0.05, 3e5, 1e4), 20000),
        'Kalman update, written out': per_call_us(lambda: kal.update(3e5 + noise[next(counter) % 100000]), 50000),
        'Kalman predict+update, filterpy': per_call_us(filterpy_step, 20000),
        'PID step': per_call_us(lambda: pid.step(3.01e5, 3e5), 50000),
        f'plant: one 1 ms period ({steps} exponential steps)': per_call_us(lambda: plant.step(5.0, 5.2, 1e-3), 5000),
        f'plant: one 1 ms period ({rk4_steps} RK4 steps)': per_call_us(lambda: rk4_plant.step(5.0, 5.2, 1e-3), 5000),
        'plant: sensor sample': per_call_us(plant.measure, 50000),
    }
    base = costs['Kalman update, written out']
    print('per-step costs (µs, and as a multiple of the written-out Kalman update):')
    for name, us in costs.items():
        print(f'  {name:<42} {us:8.2f} µs  {us / base:7.1f}x')
    if '--no-sessions' not in sys.argv:
        bench_sessions(sine, speeds['arc'])


def _cpu(stats: dict[str, object]) -> str:
    cpu = stats.get('cpu_ms_per_period') or {}
    assert isinstance(cpu, dict)
    return ', '.join(f'{n.replace("_node", "")} {v:.3f}' for n, v in cpu.items() if v is not None)


def _recorded(bag: Path, steps: int) -> str:
    """How much of the session the bag holds: samples and valve B commands of ``steps`` periods."""
    from pneumatic_arc.bag import reader

    data = reader.read(bag).data
    samples, commands = (int(np.isfinite(data[c]).sum()) for c in ('p_b_measured_pa', 'u_b_v'))
    return f'the bag holds {samples} samples and {commands} valve B commands of {steps} periods'


PER_PERIOD = {'publications': 4.2, 'callbacks': 4.0, 'taken': 5.2, 'clock_loops': 1.0}
"""A real-time period of the graph, one process a node, ARC, simulated rig (docs/graph.md, "What one
period costs"): rig/sample, the estimates and both commands published, rig/truth and arc/state every
ten periods; the Kalman node (sample), the trajectory and ARC nodes (estimates) and the recorder
(valve B) called back; the bridge (both commands) and the recorder (sample, estimates, valve A;
truth and state every ten periods) taking; and the bridge's own clock."""


def bench_message_costs() -> None:
    """What a message costs between two processes here, and the floor it puts under a period of the graph."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import message_costs

    print('what a message costs between two rclpy processes here (1 kHz, best effort; bench/message_costs.py):')
    c = message_costs.measure()
    print(f'  a 1 kHz loop sleeping to its deadlines {c["idle_loop_us"]:.1f} µs a period; a publication '
          f'{c["publish_us"]:.1f} µs; a message received with a callback {c["callback_us"]:.1f} µs, by a taken '
          f'subscription {c["taken_us"]:.1f} µs')
    n = PER_PERIOD
    floor = (n['publications'] * c['publish_us'] + n['callbacks'] * c['callback_us'] + n['taken'] * c['taken_us']
             + n['clock_loops'] * c['idle_loop_us'])
    print(f'  a real-time period of the graph, a process a node ({n["publications"]:g} publications, '
          f'{n["callbacks"]:g} callbacks, {n["taken"]:g} taken, 1 clock): {floor / 1e3:.3f} ms of CPU in '
          'messages alone')


VARIANTS = (('a process a node   ', False, True), ('composed, middleware', True, False),
            ('composed            ', True, True))
"""(label, compose, intra_process): the middleware-only composed run is the baseline of the
intra-process delivery in the same bench run (nodes/intra_process.py)."""


def bench_sessions(sine: scenario.Scenario, in_process: float) -> None:
    """Sessions through the graph (ARC, recorder on): lockstep 10 s and real time 60 s, per process and composed.

    For each: wall time, the loop against the wall clock, sensor-to-command latency, periods without
    a fresh command, and CPU per period in steady state by node process (the real-time aims).
    """
    from pneumatic_arc.experiment import session

    try:
        session.executable('plant_node')
    except session.SessionError as exc:
        print(f'sessions skipped: {exc}')
        return
    out = Path(tempfile.mkdtemp(prefix='pneumatic_arc_bench_'))
    bench_message_costs()
    print('sessions through the node graph (sine_moving, ARC, recorder on); CPU per period [ms] in steady state:')
    for i, (label, compose, intra) in enumerate(VARIANTS):
        r = session.run_session(sine, 'arc', out / f'lockstep_{i}', compose=compose, intra_process=intra, quiet=True)
        s = r.stats
        print(f'  lockstep,  {label}, {sine.duration_s:.0f} s: {r.wall_time_s:5.1f} s wall incl. start-up '
              f'(loop {s.get("real_time_factor", float("nan")):.2f}x real time, step p50 '
              f'{s.get("latency_p50_ms", float("nan")):.2f} ms; in-process runner '
              f'{in_process / s.get("real_time_factor", float("nan")):.0f}x faster); CPU {_cpu(s)}')
    sixty = out / 'sine_moving_60s.yaml'
    sixty.write_text(sine.path.read_text().replace('duration: 10.0', 'duration: 60.0'))
    long = scenario.load(sixty)
    for i, (label, compose, intra) in enumerate(VARIANTS):
        r = session.run_session(long, 'arc', out / f'realtime_{i}', mode='realtime', compose=compose,
                                intra_process=intra, quiet=True)
        s = r.stats
        steps = max(1, int(s.get('steps', 1)))
        print(f'  real time, {label}, 60 s at 1 kHz: {100.0 * s.get("missing_commands", 0) / steps:5.2f} % of periods '
              f'without a fresh command, latency p50 {s.get("latency_p50_ms", 0):.2f} / p99 '
              f'{s.get("latency_p99_ms", 0):.2f} ms, loop {s.get("real_time_factor", 0):.3f}x the wall clock, '
              f'{s.get("overruns", 0)} overruns; CPU {_cpu(s)}; {_recorded(out / f"realtime_{i}", steps)}')
        print(_stages(s, simulated=True))
    motion_long = out / 'motion_sine_60s.yaml'
    motion_long.write_text((ROOT / 'config' / 'scenarios' / 'motion_sine.yaml').read_text()
                           .replace('duration: 10.0', 'duration: 60.0'))
    r = session.run_session(scenario.load(motion_long), 'arc', out / 'realtime_motion', mode='realtime', compose=True,
                            quiet=True, motion='motion_arc')
    s = r.stats
    steps = max(1, int(s.get('steps', 1)))
    print(f'  real time, composed, motion_sine with motion_arc on valve A, 60 s at 1 kHz: '
          f'{100.0 * s.get("missing_commands", 0) / steps:5.2f} % of periods without a fresh command, latency p50 '
          f'{s.get("latency_p50_ms", 0):.2f} / p99 {s.get("latency_p99_ms", 0):.2f} ms, '
          f'{s.get("overruns", 0)} overruns; CPU {_cpu(s)}')
    bench_rig_link(long, out)
    from pneumatic_arc.bag import reader
    from pneumatic_arc.evaluation.metrics import summarize

    started = time.perf_counter()
    rec = reader.read(out / f'realtime_{len(VARIANTS) - 1}')
    summarize(rec.data, start_s=0.5, steady=False, motion=(4.0, 7.0))
    print(f'  evaluate a 60 s bag ({len(rec.data["time_s"])} periods): '
          f'{time.perf_counter() - started:.1f} s (read with rosbags, metrics)')


def bench_rig_link(long: scenario.Scenario, out: Path) -> None:
    """Real time over UDP: the graph against ``pneumatic-arc rig-target`` (its own process and clock),
    60 s at 1 kHz, measured by the target's own statistics (what a rig would see)."""
    import json

    from pneumatic_arc.experiment import session
    from pneumatic_arc.rig.target import target_process

    for i, (label, compose, intra) in enumerate(VARIANTS):
        stats_file = out / f'target_{i}.json'
        with target_process(long.path, mode='realtime', stats=stats_file) as (target, (host, port)):
            r = session.run_session(long, 'arc', out / f'udp_{i}', mode='realtime', compose=compose,
                                    intra_process=intra, quiet=True,
                                    plant_overrides={'backend': 'udp', 'rig_address': f'udp://{host}:{port}'})
            target.wait(timeout=30)
        t = json.loads(stats_file.read_text())
        periods = max(1, int(t['periods']))
        missed = 100.0 * t['missed_periods'] / periods
        print(f'  real time over UDP, {label}, 60 s at 1 kHz, at the target: {missed:5.2f} % of periods without a '
              f'fresh command, latency p50 {t["latency_p50_ms"]:.2f} / p99 {t["latency_p99_ms"]:.2f} ms, '
              f'{t["overruns"]} target overruns, {t["safe_state_periods"]} safe-state periods; CPU {_cpu(r.stats)}, '
              f'the target {t["cpu_ms_per_period"]:.3f} ms a period')
        print(_stages(r.stats, simulated=False))


def _stages(stats: dict, *, simulated: bool) -> str:
    """The bridge's split of its part of each period (rig/bridge/timing.py), p50 / p99 [ms]; for the
    simulated rig the sample is 'received' at its deadline."""
    names = {'receipt_to_publication': 'deadline to publication',
             'publication_to_commands': 'publication to commands taken at the next deadline',
             'commands_to_sent': 'commands to the simulator'} if simulated else {}
    stages = stats.get('bridge_timing') or {}
    return '    in the bridge, p50 / p99 [ms]: ' + '; '.join(
        f'{names.get(name, name.replace("_", " "))} {s["p50_ms"]:.2f} / {s["p99_ms"]:.2f}'
        for name, s in stages.items())


if __name__ == '__main__':
    main()

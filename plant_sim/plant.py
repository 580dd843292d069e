"""The simulated rig (the Plant class): hold two valve voltages for a period, integrate, sample.

The model (state layout, parameters, the ODE) is in :mod:`plant_sim.rig_model`, its integrators in
:mod:`plant_sim.integrators`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numba import njit

from plant_sim import integrators, valve
from plant_sim.params import PlantParams
from plant_sim.rig_model import (
    K_AREA,
    K_R,
    K_STROKE,
    K_V0,
    MA,
    MB,
    PA,
    PB,
    PS,
    SA,
    SB,
    YA,
    YB,
    YS,
    V,
    X,
    derivative,
    pack,
    state_size,
    tube_base,
)
from plant_sim.sensors import NormalStream, PressureSensor, read_gauge


def initial_state(p: PlantParams, pressure_b_pa: float) -> np.ndarray:
    """Rest: carriage at its start position, chambers at their start pressures and ambient
    temperature, tubes at their chamber's pressure, supply at its set pressure, spools centred
    on the valve A command that vents (0 V) and valve B's closed centre (5 V)."""
    n = p.tube_segments
    y = np.zeros(state_size(n))
    r, t = p.gas_constant_j_per_kg_k, p.ambient_temperature_k
    area = p.piston_area_m2
    x0 = p.initial_position_m
    vol_a = p.dead_volume_m3 + area * x0
    vol_b = p.dead_volume_m3 + area * (p.stroke_m - x0)
    p_a = p.initial_pressure_a_pa
    y[X] = x0
    y[PA], y[MA] = p_a, p_a * vol_a / (r * t)
    y[PB], y[MB] = pressure_b_pa, pressure_b_pa * vol_b / (r * t)
    y[PS] = p.supply_pressure_pa
    y[SA], y[SB] = 0.0, valve.CENTRE_V
    y[YA], y[YB], y[YS] = p_a, pressure_b_pa, p.supply_pressure_pa
    node_m3 = np.full(n, p.tube_volume_m3 / n)
    node_m3[0] += p.valve_port_volume_m3
    for side, pressure in (('a', p_a), ('b', pressure_b_pa)):
        base = tube_base(n, side)
        y[base:base + n] = pressure
        y[base + 2 * n:base + 3 * n] = pressure * node_m3 / (r * t)
    return y


@njit(cache=True, error_model='numpy')
def advance(y: np.ndarray, held: np.ndarray, command_a_v: float, command_b_v: float, k: np.ndarray, n: int,
            hysteresis: bool, hysteresis_v: float, step_s: float, steps: int, exponential: bool) -> None:
    """One control period: clamp both commands to 0..10 V, take up the spools' play (``held``:
    the two commands after hysteresis, in place), integrate ``steps`` steps of ``step_s``."""
    ua = min(max(command_a_v, 0.0), valve.FULL_SCALE_V)
    ub = min(max(command_b_v, 0.0), valve.FULL_SCALE_V)
    if hysteresis:
        held[0] = ua = valve.backlash(held[0], ua, hysteresis_v)
        held[1] = ub = valve.backlash(held[1], ub, hysteresis_v)
    if exponential:
        integrators.exponential(y, ua, ub, k, n, step_s, steps)
    else:
        integrators.rk4(y, ua, ub, k, n, step_s, steps)


S_AMBIENT, S_NOISE, S_RANGE, S_LSB, S_POSITION_NOISE, S_VELOCITY_NOISE, S_LAG = range(7)


def sensor_constants(p: PlantParams) -> np.ndarray:
    """The sensors' constants packed for :func:`sample`."""
    return np.array([p.ambient_pressure_pa, p.pressure_noise_std_pa, p.pressure_sensor_range_pa,
                     PressureSensor(ambient_pa=p.ambient_pressure_pa, noise_std_pa=p.pressure_noise_std_pa,
                                    range_pa=p.pressure_sensor_range_pa, bits=p.pressure_sensor_bits,
                                    quantise=p.sensor_quantisation_enabled).lsb_pa,
                     p.position_noise_std_m, p.velocity_noise_std_m_per_s, float(p.sensor_lag_enabled)])


@njit(cache=True, error_model='numpy')
def sample(y: np.ndarray, s: np.ndarray, n0: float, n1: float, n2: float, n3: float,
           n4: float) -> tuple[float, float, float, float, float]:
    """(p_a, p_b, p_s, x, v) the sensors report for five standard normal draws n0..n4."""
    lagged = s[S_LAG] > 0.5
    p_a = y[YA] if lagged else y[PA]
    p_b = y[YB] if lagged else y[PB]
    p_s = y[YS] if lagged else y[PS]
    amb, std, top, lsb = s[S_AMBIENT], s[S_NOISE], s[S_RANGE], s[S_LSB]
    return (read_gauge(p_a, n0, amb, std, top, lsb), read_gauge(p_b, n1, amb, std, top, lsb),
            read_gauge(p_s, n2, amb, std, top, lsb), y[X] + s[S_POSITION_NOISE] * n3,
            y[V] + s[S_VELOCITY_NOISE] * n4)


@njit(cache=True, error_model='numpy')
def chamber_temperatures_k(y: np.ndarray, k: np.ndarray) -> tuple[float, float]:
    """(T_a, T_b) [K] of the gas in both chambers, T = p V / (m R)."""
    area, x, r = k[K_AREA], y[X], k[K_R]
    vol_a = k[K_V0] + area * x
    vol_b = k[K_V0] + area * (k[K_STROKE] - x)
    return y[PA] * vol_a / (y[MA] * r), y[PB] * vol_b / (y[MB] * r)


@dataclass(frozen=True)
class PlantMeasurement:
    """What the rig's sensors report at one sample (absolute pressures)."""

    time_s: float
    pressure_a_pa: float
    pressure_b_pa: float
    supply_pressure_pa: float
    position_m: float
    velocity_m_per_s: float


@dataclass(frozen=True)
class PlantTruth:
    """The simulator's true state at one sample, for evaluation beside the measurement."""

    time_s: float
    pressure_a_pa: float
    pressure_b_pa: float
    supply_pressure_pa: float
    position_m: float
    velocity_m_per_s: float
    temperature_a_k: float
    temperature_b_k: float
    spool_a_v: float
    spool_b_v: float


class Plant:
    """The simulated rig: hold two valve voltages for a control period, then sample the sensors."""

    def __init__(self, params: PlantParams, *, seed: int, initial_pressure_b_pa: float | None = None) -> None:
        self.params = params
        self.packed = pack(params)
        self.segments = params.tube_segments
        p_b0 = params.initial_pressure_b_pa if params.initial_pressure_b_pa is not None else initial_pressure_b_pa
        if p_b0 is None:
            msg = 'chamber B start pressure unknown: set initial_pressure_b_pa or pass the reference start.'
            raise ValueError(msg)
        self.state = initial_state(params, p_b0)
        self.noise = NormalStream(np.random.default_rng(seed), params.sensor_noise_enabled)
        self.time_s = 0.0
        self.held = np.array([0.0, valve.CENTRE_V])
        """Both commands after the spools' hysteresis [V]."""
        self._steps: dict[float, int] = {}
        self.sensors = sensor_constants(params)

    def steps_for(self, period_s: float) -> int:
        """Integration steps in a control period of ``period_s`` (:func:`integrators.steps_per_period`)."""
        steps = self._steps.get(period_s)
        if steps is None:
            steps = self._steps[period_s] = integrators.steps_per_period(self.params, period_s)
        return steps

    def step(self, command_a_v: float, command_b_v: float, period_s: float) -> None:
        """Hold the two commands (after spool hysteresis) for ``period_s`` and integrate."""
        p = self.params
        steps = self.steps_for(period_s)
        advance(self.state, self.held, float(command_a_v), float(command_b_v), self.packed, self.segments,
                p.valve_hysteresis_enabled, p.valve_hysteresis_v, period_s / steps, steps,
                p.integrator == 'exponential')
        self.time_s += period_s

    def measure(self) -> PlantMeasurement:
        """Sample every sensor once (draws five normals from the plant's generator)."""
        return PlantMeasurement(self.time_s, *sample(self.state, self.sensors, *self.noise.take(5)))

    def truth(self) -> PlantTruth:
        """The true state now."""
        x, v, pa, _, pb, _, ps, sa, _, sb = self.state[:10].tolist()
        t_a, t_b = chamber_temperatures_k(self.state, self.packed)
        return PlantTruth(
            time_s=self.time_s, pressure_a_pa=pa, pressure_b_pa=pb, supply_pressure_pa=ps,
            position_m=x, velocity_m_per_s=v, temperature_a_k=t_a, temperature_b_k=t_b, spool_a_v=sa, spool_b_v=sb,
        )

    def total_gas_mass_kg(self) -> float:
        """Gas in both chambers, both tubes and (with droop) the supply reservoir [kg]."""
        p, y, n = self.params, self.state, self.segments
        r, t = p.gas_constant_j_per_kg_k, p.ambient_temperature_k
        mass = y[MA] + y[MB]
        if p.tube_enabled:
            for side in ('a', 'b'):
                base = tube_base(n, side)
                mass += float(np.sum(y[base + 2 * n:base + 3 * n]))
        if p.supply_droop_enabled:
            mass += y[PS] * p.supply_reservoir_volume_m3 / (r * t)
        return float(mass)

    def rhs(self, command_a_v: float, command_b_v: float) -> Callable[[float, np.ndarray], np.ndarray]:
        """f(t, y) for ``scipy.integrate.solve_ivp`` with held commands (no hysteresis applied)."""
        k, n = self.packed, self.segments

        def f(_t: float, y: np.ndarray) -> np.ndarray:
            dy = np.empty_like(y)
            derivative(y, command_a_v, command_b_v, k, n, dy)
            return dy

        return f

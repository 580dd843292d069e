"""The simulated rig (the Plant class): hold two valve voltages for a period, integrate, sample.

The model (state layout, parameters, the ODE) is in :mod:`plant_sim.rig_model`, its integrators in
:mod:`plant_sim.integrators`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from plant_sim import integrators, valve
from plant_sim.params import PlantParams
from plant_sim.rig_model import MA, MB, PA, PB, PS, SA, SB, YA, YB, YS, V, X, derivative, pack, state_size, tube_base
from plant_sim.sensors import NormalStream, PressureSensor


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
        self._held_a = 0.0
        self._held_b = valve.CENTRE_V
        self._steps: dict[float, int] = {}
        self._integrate = integrators.rk4 if params.integrator == 'rk4' else integrators.exponential
        self._sensor = PressureSensor(ambient_pa=params.ambient_pressure_pa,
                                      noise_std_pa=params.pressure_noise_std_pa,
                                      range_pa=params.pressure_sensor_range_pa, bits=params.pressure_sensor_bits,
                                      quantise=params.sensor_quantisation_enabled)

    def step(self, command_a_v: float, command_b_v: float, period_s: float) -> None:
        """Hold the two commands (after spool hysteresis) for ``period_s`` and integrate."""
        p = self.params
        ua = min(max(command_a_v, 0.0), valve.FULL_SCALE_V)
        ub = min(max(command_b_v, 0.0), valve.FULL_SCALE_V)
        if p.valve_hysteresis_enabled:
            ua = self._held_a = valve.backlash(self._held_a, ua, p.valve_hysteresis_v)
            ub = self._held_b = valve.backlash(self._held_b, ub, p.valve_hysteresis_v)
        steps = self._steps.get(period_s)
        if steps is None:
            steps = self._steps[period_s] = integrators.steps_per_period(p, period_s)
        self._integrate(self.state, ua, ub, self.packed, self.segments, period_s / steps, steps)
        self.time_s += period_s

    def measure(self) -> PlantMeasurement:
        """Sample every sensor once (draws five normals from the plant's generator)."""
        p, y = self.params, self.state
        noise = self.noise.take(5)
        slots = (YA, YB, YS) if p.sensor_lag_enabled else (PA, PB, PS)
        read = self._sensor.read
        return PlantMeasurement(
            time_s=self.time_s,
            pressure_a_pa=read(y.item(slots[0]), noise[0]),
            pressure_b_pa=read(y.item(slots[1]), noise[1]),
            supply_pressure_pa=read(y.item(slots[2]), noise[2]),
            position_m=y.item(X) + p.position_noise_std_m * noise[3],
            velocity_m_per_s=y.item(V) + p.velocity_noise_std_m_per_s * noise[4],
        )

    def truth(self) -> PlantTruth:
        """The true state now."""
        p = self.params
        x, v, pa, ma, pb, mb, ps, sa, _, sb = self.state[:10].tolist()
        area, r = p.piston_area_m2, p.gas_constant_j_per_kg_k
        vol_a = p.dead_volume_m3 + area * x
        vol_b = p.dead_volume_m3 + area * (p.stroke_m - x)
        return PlantTruth(
            time_s=self.time_s, pressure_a_pa=pa, pressure_b_pa=pb, supply_pressure_pa=ps,
            position_m=x, velocity_m_per_s=v,
            temperature_a_k=pa * vol_a / (ma * r), temperature_b_k=pb * vol_b / (mb * r),
            spool_a_v=sa, spool_b_v=sb,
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

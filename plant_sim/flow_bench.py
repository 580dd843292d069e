"""A flow bench for one valve of the simulated rig: the measurement behind the seed's Fig. 2.

For each commanded voltage the spool settles (swept up, then down, so hysteresis averages out)
and a flow meter reads the steady mass flow of one path with the other path blocked by the test
pressures: charging with the port vented to ambient, discharging with the port held at the
test pressure and the supply closed. The meter's relative noise is drawn from the generator.

:func:`play_test` measures the spool's play: the charging path swept up, then down, each way
reported on its own. On the way up the spool rests half the play below the command, on the way
down half above, so at equal flow the two sweeps are one play apart in voltage.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from plant_sim import gas, valve
from plant_sim.params import PlantParams


@dataclass(frozen=True)
class PlayTest:
    """Steady charging flows over a voltage sweep taken up, then down (absolute pressures)."""

    voltage_v: np.ndarray
    flow_up_kg_s: np.ndarray
    flow_down_kg_s: np.ndarray


@dataclass(frozen=True)
class FlowSweep:
    """Measured steady flows of one valve over a voltage sweep (absolute pressures)."""

    voltage_v: np.ndarray
    charging_flow_kg_s: np.ndarray
    discharging_flow_kg_s: np.ndarray
    test_pressure_pa: float
    ambient_pressure_pa: float
    temperature_k: float


def _valve(params: PlantParams) -> tuple[float, float, tuple[float, float, float, float, float]]:
    """The valve's full and leakage areas [m^2] and the constants of ``gas.orifice_mass_flow``
    after its areas, pressures and temperatures."""
    a_max = params.valve_max_area_m2 * params.valve_area_scale
    a_leak = params.valve_leak_area_m2 * params.valve_area_scale * float(params.valve_leakage_enabled)
    c_ch = gas.choked_flow_constant(params.gas_constant_j_per_kg_k, params.heat_capacity_ratio)
    return a_max, a_leak, (params.valve_critical_ratio, params.valve_laminar_ratio, params.valve_cd_at_zero_ratio,
                           params.valve_cd_slope, c_ch)


def sweep(params: PlantParams, voltage_v: np.ndarray, *, rng: np.random.Generator,
          meter_noise_relative: float = 0.005, test_pressure_pa: float | None = None) -> FlowSweep:
    """Measure both paths' steady flow at each voltage (see module docstring)."""
    p_test = params.supply_pressure_pa if test_pressure_pa is None else test_pressure_pa
    p_amb, t = params.ambient_pressure_pa, params.ambient_temperature_k
    a_max, a_leak, args = _valve(params)
    half = 0.5 * params.valve_hysteresis_v if params.valve_hysteresis_enabled else 0.0
    q_in = np.zeros(len(voltage_v))
    q_out = np.zeros(len(voltage_v))
    for offset in (-half, +half):  # up-sweep spool lags below the command, down-sweep above
        for i, u in enumerate(voltage_v):
            a_in, a_out = valve.path_areas(float(u) + offset, a_max, a_leak, params.valve_dead_band_v)
            q_in[i] += 0.5 * gas.orifice_mass_flow(a_in, p_test, t, p_amb, t, *args)
            q_out[i] += 0.5 * gas.orifice_mass_flow(a_out, p_test, t, p_amb, t, *args)
    q_in *= 1.0 + meter_noise_relative * rng.standard_normal(len(voltage_v))
    q_out *= 1.0 + meter_noise_relative * rng.standard_normal(len(voltage_v))
    return FlowSweep(np.asarray(voltage_v, dtype=float), q_in, q_out, p_test, p_amb, t)


def play_test(params: PlantParams, voltage_v: np.ndarray, *, rng: np.random.Generator,
              meter_noise_relative: float = 0.005) -> PlayTest:
    """The charging path's steady flow at each voltage, swept up and then down (module docstring),
    port vented to ambient at the supply pressure."""
    p_s, p_amb, t = params.supply_pressure_pa, params.ambient_pressure_pa, params.ambient_temperature_k
    a_max, a_leak, args = _valve(params)
    width = params.valve_hysteresis_v if params.valve_hysteresis_enabled else 0.0
    flows = []
    for sweep_v in (np.asarray(voltage_v, dtype=float), np.asarray(voltage_v, dtype=float)[::-1]):
        spool = float(sweep_v[0])
        q = np.zeros(len(sweep_v))
        for i, u in enumerate(sweep_v):
            spool = valve.backlash(spool, float(u), width)
            a_in, _ = valve.path_areas(spool, a_max, a_leak, params.valve_dead_band_v)
            q[i] = gas.orifice_mass_flow(a_in, p_s, t, p_amb, t, *args)
        flows.append(q * (1.0 + meter_noise_relative * rng.standard_normal(len(q))))
    return PlayTest(np.asarray(voltage_v, dtype=float), flows[0], flows[1][::-1])

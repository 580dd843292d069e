"""The simulated rig against closed forms, conservation and a tight-tolerance reference solver."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from plant_sim import Plant, PlantParams, chamber, integrators, plant, rig_model, valve
from plant_sim.param_spec import ParameterError


def quiet(**overrides: Any) -> PlantParams:
    """Defaults without sensor noise, so assertions see the physics."""
    return dataclasses.replace(PlantParams(sensor_noise_enabled=False), **overrides)


def test_adiabatic_filling_of_a_fixed_volume_is_linear_in_admitted_mass() -> None:
    """No heat, no volume change: dp/dt = k R T_in q / V exactly, whatever the pressure."""
    v, q, t_in = 1e-4, 1e-3, 293.15
    p, m = 1e5, 1e5 * v / (287.0 * t_in)
    dt = 1e-5
    for _ in range(1000):  # 10 ms of constant inflow, explicit Euler is exact for this linear p(t)
        dp = chamber.pressure_rate(p, m, v, 0.0, q, t_in, t_in, 0.0, 1.0, 287.0, 1.4)
        p, m = p + dt * dp, m + dt * q
    assert p == pytest.approx(1e5 + 1.4 * 287.0 * t_in * q * 0.01 / v, rel=1e-12)
    # and the gas warms as adiabatic compression predicts: T = p V / (m R) > T_in
    assert p * v / (m * 287.0) > t_in


def test_isothermal_filling_with_strong_heat_exchange() -> None:
    """With a huge film coefficient the gas stays at the wall temperature: p = p0 + R T q t / V."""
    v, q, t_w = 1e-4, 1e-3, 293.15
    area = chamber.wall_area_m2(v, 0.025)

    def f(_t: float, y: np.ndarray) -> list[float]:
        return [chamber.pressure_rate(y[0], y[1], v, 0.0, q, t_w, t_w, 1e5, area, 287.0, 1.4), q]

    p0 = 1e5
    sol = solve_ivp(f, (0.0, 0.02), [p0, p0 * v / (287.0 * t_w)], method='Radau', rtol=1e-10, atol=1e-12)
    assert sol.y[0, -1] == pytest.approx(p0 + 287.0 * t_w * q * 0.02 / v, rel=2e-3)


def test_choked_filling_rate_of_a_chamber_matches_the_valve_area() -> None:
    """Valve wide open into a vented, fixed chamber (no tube): initial dp/dt = k R T q_choked / V."""
    p = quiet(tube_enabled=False, valve_dynamics_enabled=False, supply_droop_enabled=False,
              sensor_lag_enabled=False, initial_position_m=0.25)
    y = plant.initial_state(p, 101325.0)
    dy = np.zeros_like(y)
    rig_model.derivative(y, 5.0, 10.0, rig_model.pack(p), p.tube_segments, dy)
    c_ch = 0.040418
    cd = p.valve_cd_at_zero_ratio + p.valve_cd_slope * 101325.0 / p.supply_pressure_pa
    a_in, _ = valve.path_areas(10.0, p.valve_max_area_m2, p.valve_leak_area_m2, p.valve_dead_band_v)
    q = cd * a_in * c_ch * p.supply_pressure_pa / math.sqrt(p.ambient_temperature_k)
    volume = p.dead_volume_m3 + p.piston_area_m2 * 0.25
    assert dy[rig_model.MB] == pytest.approx(q, rel=1e-4)
    assert dy[rig_model.PB] == pytest.approx(1.4 * 287.0 * p.ambient_temperature_k * q / volume, rel=1e-4)


def test_closed_adiabatic_chamber_compresses_isentropically() -> None:
    """No flow, no heat: the energy balance reduces to p V^k = const while the piston moves."""
    def f(t: float, y: np.ndarray) -> list[float]:
        volume = 1e-4 * (1.0 + 0.5 * math.sin(20.0 * t))
        rate = 1e-4 * 0.5 * 20.0 * math.cos(20.0 * t)
        return [chamber.pressure_rate(y[0], 1.0, volume, rate, 0.0, 293.15, 293.15, 0.0, 1.0, 287.0, 1.4)]

    sol = solve_ivp(f, (0.0, 0.3), [2e5], rtol=1e-11, atol=1e-6, dense_output=True)
    for t in np.linspace(0.0, 0.3, 7):
        volume = 1e-4 * (1.0 + 0.5 * math.sin(20.0 * t))
        assert sol.sol(t)[0] * volume**1.4 == pytest.approx(2e5 * 1e-4**1.4, rel=1e-8)


def test_mass_is_conserved_while_both_valves_work() -> None:
    rig = Plant(quiet(), seed=0, initial_pressure_b_pa=3e5)
    before = rig.total_gas_mass_kg()
    for k in range(600):
        u_a = 8.0 if k < 300 else 1.0
        u_b = 5.0 + 3.0 * math.sin(k / 40.0)
        rig.step(u_a, u_b, 1e-3)
    y = rig.state
    budget = y[rig_model.M_SUPPLIED] - y[rig_model.M_EXHAUSTED]
    assert rig.total_gas_mass_kg() - before == pytest.approx(budget, rel=1e-6, abs=1e-9)
    assert abs(budget) > 1e-4  # air really moved


def test_energy_is_conserved_between_two_gas_springs() -> None:
    """Valves shut (no leakage), no friction, no heat, no tube: the carriage oscillates between the
    two chambers and U_a + U_b + m v^2 / 2 = (p_a V_a + p_b V_b)/(k - 1) + m v^2 / 2 stays put."""
    p = quiet(valve_leakage_enabled=False, friction_enabled=False, viscous_friction_ns_per_m=0.0,
              heat_transfer_enabled=False, tube_enabled=False, initial_position_m=0.25,
              initial_pressure_a_pa=3.2e5)
    rig = Plant(p, seed=0, initial_pressure_b_pa=3e5)
    area, k, m = p.piston_area_m2, p.heat_capacity_ratio, p.moving_mass_kg

    def energy_j() -> float:
        y = rig.state
        vol_a = p.dead_volume_m3 + area * y[rig_model.X]
        vol_b = p.dead_volume_m3 + area * (p.stroke_m - y[rig_model.X])
        return (y[rig_model.PA] * vol_a + y[rig_model.PB] * vol_b) / (k - 1.0) + 0.5 * m * y[rig_model.V] ** 2

    rig.state[rig_model.SA] = valve.CENTRE_V  # valve A's spool starts at 0 V (venting): start it closed
    start, travel, kinetic = energy_j(), [], 0.0
    for _ in range(300):
        rig.step(valve.CENTRE_V, valve.CENTRE_V, 1e-3)
        travel.append(rig.state[rig_model.X])
        kinetic = max(kinetic, 0.5 * m * rig.state[rig_model.V] ** 2)
        assert energy_j() == pytest.approx(start, rel=1e-9)
    assert np.ptp(travel) > 0.01 and kinetic > 1e4 * 1e-9 * start  # it swung: 10^4 times the tolerance moved


def test_static_friction_holds_a_pressure_difference_below_breakaway() -> None:
    p = quiet(initial_position_m=0.25, valve_leakage_enabled=False, supply_droop_enabled=False)
    area = p.piston_area_m2
    held = Plant(dataclasses.replace(p, initial_pressure_a_pa=3e5 + 0.8 * p.static_friction_n / area),
                 seed=0, initial_pressure_b_pa=3e5)
    moved = Plant(dataclasses.replace(p, initial_pressure_a_pa=3e5 + 1.3 * p.static_friction_n / area),
                  seed=0, initial_pressure_b_pa=3e5)
    for rig in (held, moved):
        rig.held[0] = 5.0  # both valves closed
        for _ in range(200):
            rig.step(5.0, 5.0, 1e-3)
    assert abs(held.truth().position_m - 0.25) < 1e-6
    assert moved.truth().position_m - 0.25 > 1e-3


@pytest.mark.parametrize('integrator', integrators.INTEGRATORS)
def test_spool_step_response_is_the_second_order_closed_form(integrator: str) -> None:
    p = quiet(tube_enabled=False, valve_hysteresis_enabled=False, integrator=integrator)
    rig = Plant(p, seed=0, initial_pressure_b_pa=3e5)
    wn, zeta = 2 * math.pi * p.valve_bandwidth_hz, p.valve_damping_ratio
    wd = wn * math.sqrt(1 - zeta**2)
    for k in range(1, 11):
        rig.step(0.0, 7.0, 1e-3)
        t = k * 1e-3
        expected = 5.0 + 2.0 * (1 - math.exp(-zeta * wn * t) * (math.cos(wd * t) + zeta / math.sqrt(1 - zeta**2)
                                                                * math.sin(wd * t)))
        assert rig.truth().spool_b_v == pytest.approx(expected, abs=1e-6)  # 5e-7 of the step


@pytest.mark.parametrize('zeta', [0.3, 1.0, 2.5])
def test_exact_spool_solution_matches_a_tight_ode_solve(zeta: float) -> None:
    """Under-, critically and over-damped: valve.spool_exact against Radau on s'' = wn^2 (u - s) - 2 zeta wn s'."""
    wn, u = 2 * math.pi * 100.0, 7.0

    def f(_t: float, y: np.ndarray) -> list[float]:
        return [y[1], valve.spool_acceleration(y[0], y[1], u, wn, zeta)]

    sol = solve_ivp(f, (0.0, 4e-3), [1.0, 300.0], method='Radau', rtol=1e-12, atol=1e-12, dense_output=True)
    for t in (1e-4, 1e-3, 4e-3):
        s, w = valve.spool_exact(1.0, 300.0, u, wn, zeta, t)
        expected = sol.sol(t)
        assert s == pytest.approx(expected[0], abs=1e-8)
        assert w == pytest.approx(expected[1], abs=1e-5 * wn)


def test_phi_functions_are_continuous_across_the_series_switch() -> None:
    """Series and closed form of phi_1..3 agree at the switch, and give 1, 1/2, 1/6 at zero."""
    below = integrators.phi_functions(-integrators.PHI_SERIES_BELOW * (1 - 1e-12))
    above = integrators.phi_functions(-integrators.PHI_SERIES_BELOW * (1 + 1e-12))
    assert below == pytest.approx(above, rel=1e-12)
    assert integrators.phi_functions(0.0) == (1.0, 0.5, 1.0 / 6.0)
    z = -8.0  # a stiff port mode
    assert integrators.phi_functions(z)[0] == pytest.approx((math.exp(z) - 1) / z, rel=1e-14)


def test_tube_carries_a_pressure_wave_at_the_adiabatic_speed_of_sound() -> None:
    """The valve opens into a 2 m line of 20 nodes: the wave it sends passes node 5 and node 20,
    1.5 m apart, L / sqrt(k R T) apart in time (plant_sim.tube: 343 m/s, not the isothermal 290 m/s,
    18 % slower), timed where the wave has risen 5 kPa, within 5 %. A small wave (supply 20 kPa
    above the line): a strong one travels at c + u, faster by the gas's own speed."""
    p = quiet(tube_segments=20, tube_length_m=2.0, valve_dynamics_enabled=False, sensor_lag_enabled=False,
              initial_position_m=0.25, integration_step_s=2.5e-6, supply_pressure_pa=2.2e5,
              supply_droop_enabled=False)
    rig = Plant(p, seed=0, initial_pressure_b_pa=2e5)
    rig.held[1] = 10.0
    base = rig_model.tube_base(p.tube_segments, 'b')
    near, far = 4, p.tube_segments - 1
    rise: dict[int, list[float]] = {near: [], far: []}
    for _ in range(800):
        rig.step(0.0, 10.0, 1e-5)
        for node, values in rise.items():
            values.append(rig.state[base + node] - 2e5)
    t = np.arange(1, 801) * 1e-5

    def passes(node: int, level_pa: float = 5e3) -> float:
        x = np.asarray(rise[node])
        i = int(np.argmax(x > level_pa))
        assert i > 0, 'the wave never got there'
        return float(np.interp(level_pa, [x[i - 1], x[i]], [t[i - 1], t[i]]))

    delay = passes(far) - passes(near)
    distance = (far - near) * p.tube_length_m / p.tube_segments
    adiabatic = distance / math.sqrt(1.4 * 287.0 * p.ambient_temperature_k)
    isothermal = distance / math.sqrt(287.0 * p.ambient_temperature_k)
    print(f'wave over {distance:.2f} m: {delay * 1e3:.3f} ms; adiabatic {adiabatic * 1e3:.3f} ms, '
          f'isothermal {isothermal * 1e3:.3f} ms')
    assert delay == pytest.approx(adiabatic, rel=0.05)


ACCURACY_BOUNDS_PA = {'rk4': (0.2, 3.0), 'exponential': (3.0, 3.0)}
"""Chamber pressure error against Radau over 40 ms: (while the carriage slides, with its reversal)."""


@pytest.mark.parametrize('integrator', integrators.INTEGRATORS)
def test_fixed_step_integrator_matches_solve_ivp_at_tight_tolerance(integrator: str) -> None:
    """Reference scenario conditions, commands changing every period: the integrator at its
    automatic step against Radau at 1e-10."""
    p = quiet(valve_hysteresis_enabled=False, initial_position_m=0.1, integrator=integrator)
    assert p.integration_step_s == 0.0  # the default: integrators.stable_step_s chooses
    rig = Plant(p, seed=0, initial_pressure_b_pa=3e5)
    y = rig.state.copy()
    scale = np.maximum(np.abs(y), 1.0)
    scale[rig_model.MA] = scale[rig_model.MB] = 1e-4
    n = p.tube_segments
    for side in ('a', 'b'):
        masses = rig_model.tube_base(n, side) + 2 * n
        scale[masses:masses + n] = 1e-6
    worst = worst_pa = smooth_pa = 0.0
    turned_at = None
    for k in range(40):
        u_a, u_b = 7.0, 5.0 + 2.0 * math.sin(k / 5.0)
        sol = solve_ivp(rig.rhs(u_a, u_b), (0.0, 1e-3), y, method='Radau', rtol=1e-10, atol=1e-10 * scale)
        if turned_at is None and y[rig_model.V] * sol.y[rig_model.V, -1] < 0.0:
            turned_at = k  # the carriage stops and turns: through the friction law's stick band
        y = sol.y[:, -1]
        rig.step(u_a, u_b, 1e-3)
        worst = max(worst, float(np.max(np.abs(rig.state - y) / scale)))
        pa, pb = rig_model.PA, rig_model.PB
        worst_pa = max(worst_pa, abs(rig.state[pa] - y[pa]), abs(rig.state[pb] - y[pb]))
        if turned_at is None:
            smooth_pa = worst_pa
    print(f'{integrator} at {integrators.stable_step_s(p) * 1e6:.1f} us against Radau over 40 ms: worst scaled '
          f'state error {worst:.2e}, chamber pressures {smooth_pa:.3f} Pa until the carriage turned (period '
          f'{turned_at}), {worst_pa:.3f} Pa with it')
    assert worst < 1e-2
    # sensor noise is 500 Pa, one 16-bit count 15 Pa; the friction law's stick band is not smooth,
    # so across a reversal RK4 is first order there (measured: 1.85 Pa at the automatic step, 0.45 Pa
    # at half of it); the exponential integrator at 200 us: 2.6 Pa, most of it in one period 5-6 ms
    # after valve A's step (not traced further)
    smooth_bound, bound = ACCURACY_BOUNDS_PA[integrator]
    assert turned_at is not None and smooth_pa < smooth_bound
    assert worst_pa < bound


def test_automatic_step_stays_inside_rk4_stability_for_the_stiffest_mode() -> None:
    """Filling chamber B to the supply holds the valve port in the laminar tail, the rig's stiffest
    mode: RK4's automatic step matches a fine step there, a step 20 % beyond the predicted RK4 limit
    does not (so the predicted limit is the real one)."""
    p = quiet(initial_position_m=0.0, integrator='rk4')
    limit_s = integrators.RK4_STABILITY_LIMIT / integrators.fastest_mode_per_s(p)
    final = {}
    for name, step_s in (('fine', 1e-5), ('auto', 0.0), ('beyond', 1.2 * limit_s)):
        rig = Plant(dataclasses.replace(p, integration_step_s=step_s), seed=0, initial_pressure_b_pa=1.2e5)
        for _ in range(1500):
            rig.step(0.0, 10.0, 1e-3)
        final[name] = rig.state[rig_model.PB]
    print(f"limit {limit_s * 1e6:.1f} us, auto {integrators.stable_step_s(p) * 1e6:.1f} us; final chamber B "
          f"pressure fine {final['fine']:.2f}, auto {final['auto']:.2f}, beyond {final['beyond']:.2f} Pa")
    assert abs(final['auto'] - final['fine']) < 1.0
    assert abs(final['beyond'] - final['fine']) > 10.0


@pytest.mark.parametrize('tube', [True, False])
def test_exponential_integrator_holds_the_stiff_port_beyond_rk4s_limit(tube: bool) -> None:
    """Filling chamber B to the supply, then venting both chambers: the exponential integrator at
    its automatic step (with the tube 3x RK4's stability limit for the port) stays near RK4 at 10 µs,
    with the tube and without (where the chamber is the port). Measured: 1.25 Pa with the tube (RK4
    at its own automatic step 0.18 Pa); 5.9 Pa without, where chamber B vents at full opening (RK4
    at its 100 µs: 1.4 Pa), 2 % of a sensor noise's standard deviation."""
    p = quiet(initial_position_m=0.0, tube_enabled=tube)
    exp_rig = Plant(p, seed=0, initial_pressure_b_pa=1.2e5)
    fine = Plant(dataclasses.replace(p, integrator='rk4', integration_step_s=1e-5), seed=0, initial_pressure_b_pa=1.2e5)
    rk4_limit_s = integrators.RK4_STABILITY_LIMIT / integrators.modes_per_s(p)['valve port']
    assert integrators.stable_step_s(p) > (3.0 * rk4_limit_s if tube else 0.0)
    worst = 0.0
    for k in range(1500):
        u_a, u_b = (0.0 if k < 1000 else 3.0), (10.0 if k < 700 else 0.0)
        exp_rig.step(u_a, u_b, 1e-3)
        fine.step(u_a, u_b, 1e-3)
        worst = max(worst, abs(exp_rig.state[rig_model.PB] - fine.state[rig_model.PB]),
                    abs(exp_rig.state[rig_model.PA] - fine.state[rig_model.PA]))
    print(f'tube {tube}: step {integrators.stable_step_s(p) * 1e6:.0f} us, RK4 limit {rk4_limit_s * 1e6:.1f} us, '
          f'worst chamber pressure difference {worst:.3f} Pa')
    assert worst < (2.0 if tube else 8.0)


def test_supply_droops_under_heavy_flow_by_a_few_percent() -> None:
    p = quiet(initial_position_m=0.0)
    rig = Plant(p, seed=0, initial_pressure_b_pa=1.2e5)
    lowest = p.supply_pressure_pa
    for _ in range(100):
        rig.step(0.0, 10.0, 1e-3)
        lowest = min(lowest, rig.truth().supply_pressure_pa)
    droop = 1 - lowest / p.supply_pressure_pa
    assert 0.01 < droop < 0.10


def test_bad_plant_parameters_are_refused_with_their_name() -> None:
    with pytest.raises(ParameterError, match='bore_m'):
        PlantParams(bore_m=-0.01)
    with pytest.raises(ParameterError, match='static_friction_n'):
        PlantParams(static_friction_n=5.0)
    with pytest.raises(ParameterError, match='initial_position_m'):
        PlantParams(initial_position_m=0.6)


def test_sensor_noise_is_reproducible_for_a_seed() -> None:
    a = Plant(PlantParams(), seed=3, initial_pressure_b_pa=3e5)
    b = Plant(PlantParams(), seed=3, initial_pressure_b_pa=3e5)
    assert a.measure() == b.measure()
    c = Plant(PlantParams(), seed=4, initial_pressure_b_pa=3e5)
    assert a.measure() != c.measure()


def test_noise_drawn_in_blocks_is_the_stream_of_one_draw_a_sample() -> None:
    from plant_sim.sensors import NormalStream

    stream = NormalStream(np.random.default_rng(7), enabled=True)
    rng = np.random.default_rng(7)
    for count in [5] * (2 * NormalStream.BLOCK // 5 + 3) + [NormalStream.BLOCK + 9, 1]:  # across block edges
        assert stream.take(count) == rng.standard_normal(count).tolist()  # bit for bit
    mixed = NormalStream(np.random.default_rng(3), enabled=True)
    rng = np.random.default_rng(3)
    for count in (5, 7, 3 * NormalStream.BLOCK, 2, 4090, 11):  # take and take_array interleaved, across blocks
        assert mixed.take(count) == rng.standard_normal(count).tolist()
        assert mixed.take_array(count).tolist() == rng.standard_normal(count).tolist()
    idle = NormalStream(np.random.default_rng(7), enabled=False)
    assert idle.take(5) == [0.0] * 5 and idle.rng.standard_normal() == np.random.default_rng(7).standard_normal()

"""The rig's model: state layout, the packed parameters and the ODE dy/dt = f(y, u_a, u_b).

State vector (SI, absolute pressures), with n tube segments:

====  ==============================================================
0     carriage position x [m] (0 at chamber A's end stop)
1     carriage velocity [m/s]
2, 3  chamber A pressure [Pa], mass [kg]
4, 5  chamber B pressure [Pa], mass [kg]
6     supply reservoir pressure [Pa]
7, 8  valve A spool [V] and its rate [V/s]
9, 10 valve B spool [V] and its rate [V/s]
11-13 lagged pressure sensor states A, B, supply [Pa]
14    mass delivered by the regulator so far [kg]
15    mass exhausted to ambient so far [kg]
16..  tube A: n node pressures, n flows (into the chamber), n node masses [Pa, kg/s, kg]; then tube B
====  ==============================================================

The derivative is compiled with numba; the same function serves the fixed-step integrators
(:mod:`plant_sim.integrators`) and ``scipy.integrate.solve_ivp`` (see :func:`plant_sim.plant.Plant.rhs`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from plant_sim import chamber, gas, piston, supply, tube, valve
from plant_sim.params import PlantParams

# --- slots of the packed parameter vector -------------------------------------------------
(K_R, K_GAMMA, K_T_AMB, K_P_AMB, K_P_SET, K_A_LINE, K_V_RES, K_DROOP, K_A_MAX, K_A_LEAK, K_DB,
 K_WN, K_ZETA, K_SPOOL_ON, K_B, K_LAM, K_CD0, K_CD1, K_C_CH, K_AREA, K_BORE, K_STROKE, K_V0,
 K_MASS, K_FC, K_FS, K_VS, K_BV, K_VSTICK, K_FRICTION_ON, K_KSTOP, K_CSTOP, K_TUBE_ON, K_SEG_LEN,
 K_SEG_VOL, K_PORT_VOL, K_TUBE_D, K_MU, K_H, K_HEAT_ON, K_SENSOR_TAU, K_LAG_ON, K_TUBE_H) = range(43)
N_PACKED = 43

# --- state slots ----------------------------------------------------------------------------
X, V, PA, MA, PB, MB, PS, SA, WA, SB, WB, YA, YB, YS, M_SUPPLIED, M_EXHAUSTED = range(16)
N_FIXED_STATES = 16


def state_size(tube_segments: int) -> int:
    """Length of the state vector for ``tube_segments`` segments per tube."""
    return N_FIXED_STATES + 2 * TUBE_STATES * tube_segments


TUBE_STATES = 3
"""States of one tube segment: its node's pressure, the flow out of it, its node's gas mass."""


def tube_base(tube_segments: int, side: str) -> int:
    """Index of the first state of tube ``side`` ('a' or 'b'): n pressures, n flows, n masses follow."""
    return N_FIXED_STATES + (0 if side == 'a' else TUBE_STATES * tube_segments)


def pack(p: PlantParams) -> np.ndarray:
    """The parameter vector the compiled derivative reads."""
    k = np.zeros(N_PACKED)
    k[K_R] = p.gas_constant_j_per_kg_k
    k[K_GAMMA] = p.heat_capacity_ratio
    k[K_T_AMB] = p.ambient_temperature_k
    k[K_P_AMB] = p.ambient_pressure_pa
    k[K_P_SET] = p.supply_pressure_pa
    k[K_A_LINE] = p.supply_line_area_m2
    k[K_V_RES] = p.supply_reservoir_volume_m3
    k[K_DROOP] = float(p.supply_droop_enabled)
    k[K_A_MAX] = p.valve_max_area_m2 * p.valve_area_scale
    k[K_A_LEAK] = p.valve_leak_area_m2 * p.valve_area_scale * float(p.valve_leakage_enabled)
    k[K_DB] = p.valve_dead_band_v
    k[K_WN] = 2.0 * math.pi * p.valve_bandwidth_hz
    k[K_ZETA] = p.valve_damping_ratio
    k[K_SPOOL_ON] = float(p.valve_dynamics_enabled)
    k[K_B] = p.valve_critical_ratio
    k[K_LAM] = p.valve_laminar_ratio
    k[K_CD0] = p.valve_cd_at_zero_ratio
    k[K_CD1] = p.valve_cd_slope
    k[K_C_CH] = gas.choked_flow_constant(p.gas_constant_j_per_kg_k, p.heat_capacity_ratio)
    k[K_AREA] = p.piston_area_m2
    k[K_BORE] = p.bore_m
    k[K_STROKE] = p.stroke_m
    k[K_V0] = p.dead_volume_m3
    k[K_MASS] = p.moving_mass_kg
    k[K_FC] = p.coulomb_friction_n
    k[K_FS] = p.static_friction_n
    k[K_VS] = p.stribeck_velocity_m_per_s
    k[K_BV] = p.viscous_friction_ns_per_m
    k[K_VSTICK] = p.stick_velocity_m_per_s
    k[K_FRICTION_ON] = float(p.friction_enabled)
    k[K_KSTOP] = p.end_stop_stiffness_n_per_m
    k[K_CSTOP] = p.end_stop_damping_ns_per_m
    k[K_TUBE_ON] = float(p.tube_enabled)
    k[K_SEG_LEN] = p.tube_length_m / p.tube_segments
    k[K_SEG_VOL] = p.tube_volume_m3 / p.tube_segments
    k[K_PORT_VOL] = p.valve_port_volume_m3
    k[K_TUBE_D] = p.tube_inner_diameter_m
    k[K_MU] = p.air_viscosity_pa_s
    k[K_H] = p.wall_heat_transfer_w_per_m2_k
    k[K_HEAT_ON] = float(p.heat_transfer_enabled)
    k[K_SENSOR_TAU] = p.pressure_sensor_lag_s
    k[K_LAG_ON] = float(p.sensor_lag_enabled)
    k[K_TUBE_H] = tube.film_coefficient_w_per_m2_k(p.tube_nusselt_number, p.gas_thermal_conductivity_w_per_m_k,
                                                   p.tube_inner_diameter_m)
    return k


@njit(cache=True, error_model='numpy', inline='always')
def _orifice(area: float, p1: float, t1: float, p2: float, t2: float, k: np.ndarray) -> float:
    return gas.orifice_mass_flow(area, p1, t1, p2, t2, k[K_B], k[K_LAM], k[K_CD0], k[K_CD1], k[K_C_CH])


@njit(cache=True, error_model='numpy', inline='always')
def _valve_port_flows(spool_v: float, command_v: float, p_port: float, t_port: float, p_supply: float,
                      k: np.ndarray) -> tuple[float, float, float]:
    """(net flow into the port, drawn from supply, exhausted) [kg/s] of one valve."""
    s = spool_v if k[K_SPOOL_ON] > 0.5 else command_v
    a_in, a_out = valve.path_areas(s, k[K_A_MAX], k[K_A_LEAK], k[K_DB])
    t_amb = k[K_T_AMB]
    q_in = _orifice(a_in, p_supply, t_amb, p_port, t_port, k)
    q_out = _orifice(a_out, p_port, t_port, k[K_P_AMB], t_amb, k)
    return q_in - q_out, q_in, q_out


@njit(cache=True, error_model='numpy', inline='always')
def _valve_and_tube(y: np.ndarray, dy: np.ndarray, base: int, s_slot: int, command_v: float, p_chamber: float,
                    t_chamber: float, p_supply: float, k: np.ndarray, n: int) -> tuple[float, float, float, float]:
    """Spool, valve and tube of one side; writes their derivatives and returns (flow into the chamber
    [kg/s], the enthalpy it carries over c_p [K kg/s], flow drawn from supply, flow exhausted [kg/s]).

    Each tube node is an open volume with its own gas (mass and energy balance, as a chamber, see
    :mod:`plant_sim.tube`); every flow carries the temperature of the volume it leaves (upwind), the
    same enthalpy leaving one volume and entering the next."""
    if k[K_SPOOL_ON] > 0.5:
        dy[s_slot] = y[s_slot + 1]
        dy[s_slot + 1] = valve.spool_acceleration(y[s_slot], y[s_slot + 1], command_v, k[K_WN], k[K_ZETA])
    t_amb = k[K_T_AMB]
    if k[K_TUBE_ON] < 0.5:
        net, q_in, q_out = _valve_port_flows(y[s_slot], command_v, p_chamber, t_chamber, p_supply, k)
        return net, chamber.carried_enthalpy(net, t_amb, t_chamber), q_in, q_out
    r, kap = k[K_R], k[K_GAMMA]
    seg_vol, seg_len, diameter = k[K_SEG_VOL], k[K_SEG_LEN], k[K_TUBE_D]
    tube_area = math.pi * diameter * diameter / 4.0
    wall_area = math.pi * diameter * seg_len
    h = k[K_TUBE_H] * k[K_HEAT_ON]
    masses = base + 2 * n
    node_vol = seg_vol + k[K_PORT_VOL]
    inv_node, inv_seg = 1.0 / node_vol, 1.0 / seg_vol  # density m / V = p / (R T) of a node
    t_up = y[base] * node_vol / (y[masses] * r)
    q_valve, q_in, q_out = _valve_port_flows(y[s_slot], command_v, y[base], t_up, p_supply, k)
    # enthalpy flow into node 0 over c_p: supply gas at ambient temperature in, the node's gas out
    enthalpy_prev = t_amb * q_in - t_up * q_out
    q_prev = q_valve
    for i in range(n):
        p_up = y[base + i]
        rho_up = y[masses + i] * (inv_node if i == 0 else inv_seg)
        if i < n - 1:
            p_down = y[base + i + 1]
            t_down = p_down * seg_vol / (y[masses + i + 1] * r)
            rho_down = y[masses + i + 1] * inv_seg
        else:
            p_down, t_down = p_chamber, t_chamber
            rho_down = p_chamber / (t_chamber * r)
        q = y[base + n + i]
        rho = 0.5 * (rho_up + rho_down)
        loss = tube.friction_pressure_loss(q, rho, seg_len, diameter, k[K_MU])
        dy[base + n + i] = tube_area / seg_len * (p_up - p_down - loss)
        enthalpy = chamber.carried_enthalpy(q, t_up, t_down)
        dy[masses + i] = q_prev - q
        dy[base + i] = tube.node_pressure_rate(enthalpy_prev - enthalpy, h * wall_area * (t_amb - t_up),
                                               node_vol, r, kap)
        enthalpy_prev, q_prev = enthalpy, q
        t_up, node_vol = t_down, seg_vol
    return q_prev, enthalpy_prev, q_in, q_out


@njit(cache=True, error_model='numpy')
def derivative(y: np.ndarray, u_a: float, u_b: float, k: np.ndarray, n: int, dy: np.ndarray) -> None:
    """dy/dt of the whole rig for held valve commands ``u_a``, ``u_b`` [V]; writes ``dy``."""
    r, kap, t_amb = k[K_R], k[K_GAMMA], k[K_T_AMB]
    area, stroke, v0 = k[K_AREA], k[K_STROKE], k[K_V0]
    x, vel = y[X], y[V]
    vol_a = v0 + area * x
    vol_b = v0 + area * (stroke - x)
    p_s = y[PS]
    t_a = y[PA] * vol_a / (y[MA] * r)
    t_b = y[PB] * vol_b / (y[MB] * r)
    dy[:] = 0.0
    into_a, enthalpy_a, draw_a, exhaust_a = _valve_and_tube(y, dy, N_FIXED_STATES, SA, u_a, y[PA], t_a, p_s, k, n)
    into_b, enthalpy_b, draw_b, exhaust_b = _valve_and_tube(y, dy, N_FIXED_STATES + TUBE_STATES * n, SB, u_b, y[PB],
                                                            t_b, p_s, k, n)
    draw = draw_a + draw_b
    exhaust = exhaust_a + exhaust_b
    into_chamber = (into_a, into_b)
    heat_on = k[K_H] * k[K_HEAT_ON]
    bore = k[K_BORE]
    dy[MA] = into_chamber[0]
    dy[PA] = chamber.pressure_rate_of_enthalpy(y[PA], y[MA], vol_a, area * vel, enthalpy_a, t_amb, heat_on,
                                               chamber.wall_area_m2(vol_a, bore), r, kap)
    dy[MB] = into_chamber[1]
    dy[PB] = chamber.pressure_rate_of_enthalpy(y[PB], y[MB], vol_b, -area * vel, enthalpy_b, t_amb, heat_on,
                                               chamber.wall_area_m2(vol_b, bore), r, kap)
    if k[K_DROOP] > 0.5:
        q_reg = _orifice(k[K_A_LINE], k[K_P_SET], t_amb, p_s, t_amb, k)
        dy[PS] = supply.reservoir_pressure_rate(q_reg, draw, k[K_V_RES], r, t_amb)
        dy[M_SUPPLIED] = q_reg
    else:
        dy[M_SUPPLIED] = draw
    dy[M_EXHAUSTED] = exhaust
    force = (y[PA] - y[PB]) * area + piston.end_stop_force(x, vel, stroke, k[K_KSTOP], k[K_CSTOP])
    dy[X] = vel
    dy[V] = piston.acceleration(vel, force, k[K_MASS], k[K_FC], k[K_FS], k[K_VS], k[K_BV], k[K_VSTICK],
                                k[K_FRICTION_ON] > 0.5)
    if k[K_LAG_ON] > 0.5:
        tau = k[K_SENSOR_TAU]
        dy[YA] = (y[PA] - y[YA]) / tau
        dy[YB] = (y[PB] - y[YB]) / tau
        dy[YS] = (p_s - y[YS]) / tau


@njit(cache=True, error_model='numpy')
def port_slope_per_s(y: np.ndarray, command_v: float, s_slot: int, port: int, volume_m3: float,
                     temperature_k: float, p_supply: float, k: np.ndarray, relative_step: float) -> float:
    """d(dp/dt)/dp [1/s] of a valve port's pressure through its valve's two flows alone: the rig's
    stiff mode (:mod:`plant_sim.integrators`). dp/dt holds k R / V (T_in q_in - T q_out), so
    the slope is k R / V (T_in dq_in/dp - T dq_out/dp), by one forward difference."""
    p = y[port]
    d = relative_step * p
    a_in, a_out = valve.path_areas(y[s_slot] if k[K_SPOOL_ON] > 0.5 else command_v, k[K_A_MAX], k[K_A_LEAK], k[K_DB])
    t_amb, t = k[K_T_AMB], temperature_k
    d_in = _orifice(a_in, p_supply, t_amb, p + d, t, k) - _orifice(a_in, p_supply, t_amb, p, t, k)
    d_out = _orifice(a_out, p + d, t, k[K_P_AMB], t_amb, k) - _orifice(a_out, p, t, k[K_P_AMB], t_amb, k)
    return k[K_GAMMA] * k[K_R] / volume_m3 * (t_amb * d_in - t * d_out) / d


@njit(cache=True, error_model='numpy')
def port_slopes_per_s(y: np.ndarray, u_a: float, u_b: float, k: np.ndarray, n: int,
                      relative_step: float) -> tuple[int, float, int, float]:
    """(state index, :func:`port_slope_per_s`) of valve A's port, then valve B's: the first tube
    node, or the chamber itself without a tube."""
    r = k[K_R]
    if k[K_TUBE_ON] > 0.5:
        volume = k[K_SEG_VOL] + k[K_PORT_VOL]
        port_a, port_b = N_FIXED_STATES, N_FIXED_STATES + TUBE_STATES * n
        t_a = y[port_a] * volume / (y[port_a + 2 * n] * r)
        t_b = y[port_b] * volume / (y[port_b + 2 * n] * r)
        vol_a = vol_b = volume
    else:
        port_a, port_b = PA, PB
        vol_a = k[K_V0] + k[K_AREA] * y[X]
        vol_b = k[K_V0] + k[K_AREA] * (k[K_STROKE] - y[X])
        t_a, t_b = y[PA] * vol_a / (y[MA] * r), y[PB] * vol_b / (y[MB] * r)
    return (port_a, port_slope_per_s(y, u_a, SA, port_a, vol_a, t_a, y[PS], k, relative_step),
            port_b, port_slope_per_s(y, u_b, SB, port_b, vol_b, t_b, y[PS], k, relative_step))

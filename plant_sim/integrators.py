"""The plant's fixed-step integrators over one control period, with the valve commands held.

``rk4``: classical Runge-Kutta. Its step is set by stability, not accuracy: the stiffest mode of
the rig, the valve port in the laminar tail of the flow law (about 4e4 1/s), allows 52 µs, so a
1 ms period takes 20 steps, 80 evaluations of the derivative.

``exponential``: the same four stages, but the modes that limit RK4's step are solved exactly.

- Cox & Matthews' ETDRK4 with a diagonal linear part L (Cox, Matthews, J. Comput. Phys. 176,
  2002): write dy/dt = L y + N(y) with N = f - L y; with z = h L (element-wise),

  .. math::

      a &= e^{z/2} y + \\tfrac{h}{2}\\varphi_1(z/2) N(y), \\qquad
      b = e^{z/2} y + \\tfrac{h}{2}\\varphi_1(z/2) N(a), \\\\
      c &= e^{z/2} a + \\tfrac{h}{2}\\varphi_1(z/2) \\big(2N(b) - N(y)\\big), \\\\
      y^+ &= e^{z} y + h\\big[(\\varphi_1 - 3\\varphi_2 + 4\\varphi_3) N(y)
            + 2(\\varphi_2 - 2\\varphi_3)(N(a) + N(b)) + (4\\varphi_3 - \\varphi_2) N(c)\\big]

  with :math:`\\varphi_k(z) = \\sum_j z^j/(j+k)!`. L is non-zero only for the two valve ports'
  pressures (the slope of their derivative through their valve's flows, by one difference at the
  start of each step, :func:`plant_sim.rig_model.port_slopes_per_s`)
  and the three sensor lags (-1/tau, exact); every other state takes RK4's arithmetic exactly,
  since ETDRK4 with L = 0 is RK4.
- The spools (second-order, linear, command held) take their exact solution at every stage
  (:func:`plant_sim.valve.spool_exact`).

So the step follows accuracy and the slower explicit modes (the stick band of friction, the end
stop, the tube's acoustics): 5 steps a millisecond, 20 evaluations of the derivative and 10 of
the two valves' flows. Checked against Radau in the tests, with the errors quoted in docs/explanation/realtime.md.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from plant_sim import gas, piston, tube, valve
from plant_sim.params import PlantParams
from plant_sim.rig_model import (
    K_LAG_ON,
    K_SENSOR_TAU,
    K_SPOOL_ON,
    K_TUBE_ON,
    K_WN,
    K_ZETA,
    N_FIXED_STATES,
    PA,
    PB,
    SA,
    SB,
    TUBE_STATES,
    YA,
    YB,
    YS,
    derivative,
    port_slopes_per_s,
)

INTEGRATORS = ('rk4', 'exponential')

PORT_DIFFERENCE = 1e-6
"""Relative perturbation of a port pressure for its slope (the laminar tail is 1e-3 wide)."""
PHI_SERIES_BELOW = 0.5
"""|z| below which phi_1..3 come from their Taylor series (the closed forms cancel there)."""


@njit(cache=True, error_model='numpy')
def _clamp_spools(y: np.ndarray, k: np.ndarray) -> None:
    """A spool at its end stop stays there: position clipped to 0..10 V, rate zeroed."""
    if k[K_SPOOL_ON] > 0.5:
        for s in (SA, SB):
            if y[s] < 0.0 or y[s] > valve.FULL_SCALE_V:
                y[s] = min(max(y[s], 0.0), valve.FULL_SCALE_V)
                y[s + 1] = 0.0


@njit(cache=True, error_model='numpy')
def rk4(y: np.ndarray, u_a: float, u_b: float, k: np.ndarray, n: int, step_s: float, steps: int) -> None:
    """Advance ``y`` in place by ``steps`` classical RK4 steps of ``step_s`` with held commands."""
    size = y.shape[0]
    work = np.empty((5, size))
    k1, k2, k3, k4, tmp = work[0], work[1], work[2], work[3], work[4]
    h = step_s
    for _ in range(steps):
        derivative(y, u_a, u_b, k, n, k1)
        for i in range(size):
            tmp[i] = y[i] + 0.5 * h * k1[i]
        derivative(tmp, u_a, u_b, k, n, k2)
        for i in range(size):
            tmp[i] = y[i] + 0.5 * h * k2[i]
        derivative(tmp, u_a, u_b, k, n, k3)
        for i in range(size):
            tmp[i] = y[i] + h * k3[i]
        derivative(tmp, u_a, u_b, k, n, k4)
        for i in range(size):
            y[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
        _clamp_spools(y, k)


@njit(cache=True, error_model='numpy')
def phi_functions(z: float) -> tuple[float, float, float]:
    """(phi_1, phi_2, phi_3)(z): phi_1 = (e^z - 1)/z, phi_2 = (e^z - 1 - z)/z^2,
    phi_3 = (e^z - 1 - z - z^2/2)/z^3; 1, 1/2, 1/6 at z = 0."""
    if abs(z) < PHI_SERIES_BELOW:
        # phi_k = sum_j z^j / (j + k)!; 18 terms reach rounding for |z| < 0.5
        p1 = p2 = p3 = 0.0
        power = 1.0
        c1, c2, c3 = 1.0, 0.5, 1.0 / 6.0
        for j in range(18):
            p1 += power * c1
            p2 += power * c2
            p3 += power * c3
            power *= z
            c1 /= j + 2
            c2 /= j + 3
            c3 /= j + 4
        return p1, p2, p3
    e = math.expm1(z)
    return e / z, (e - z) / (z * z), (e - z - 0.5 * z * z) / (z * z * z)


@njit(cache=True, error_model='numpy')
def _weights(z: float, h: float, out: np.ndarray, i: int) -> None:
    """ETDRK4's six coefficients of one state with z = h L_i, into column ``i`` of ``out``:
    e^z, e^(z/2), h/2 phi_1(z/2), phi_1 - 3 phi_2 + 4 phi_3, phi_2 - 2 phi_3, 4 phi_3 - phi_2.
    One exponential: e^(z/2) - 1 = expm1(z/2), e^z - 1 = (e^(z/2) - 1)(e^(z/2) + 1)."""
    half = 0.5 * z
    if abs(z) < 2.0 * PHI_SERIES_BELOW:
        p1, p2, p3 = phi_functions(z)
        out[0, i] = math.exp(z)
        out[1, i] = math.exp(half)
        out[2, i] = 0.5 * h * phi_functions(half)[0]
    else:
        em_half = math.expm1(half)
        em = em_half * (em_half + 2.0)
        p1, p2, p3 = em / z, (em - z) / (z * z), (em - z - 0.5 * z * z) / (z * z * z)
        out[0, i] = em + 1.0
        out[1, i] = em_half + 1.0
        out[2, i] = 0.5 * h * (em_half / half)
    out[3, i] = p1 - 3.0 * p2 + 4.0 * p3
    out[4, i] = p2 - 2.0 * p3
    out[5, i] = 4.0 * p3 - p2


@njit(cache=True, error_model='numpy')
def exponential(y: np.ndarray, u_a: float, u_b: float, k: np.ndarray, n: int, step_s: float, steps: int) -> None:
    """Advance ``y`` in place by ``steps`` exponential RK4 steps of ``step_s`` (module docstring)."""
    size = y.shape[0]
    work = np.empty((14, size))
    fy, fa, fb, fc, a, b, c, lin = work[0], work[1], work[2], work[3], work[4], work[5], work[6], work[7]
    coef = work[8:14]
    h = step_s
    lin[:] = 0.0
    port_a, port_b = (N_FIXED_STATES, N_FIXED_STATES + TUBE_STATES * n) if k[K_TUBE_ON] > 0.5 else (PA, PB)
    lagged = k[K_LAG_ON] > 0.5
    stiff = (port_a, port_b, YA, YB, YS)
    n_stiff = 5 if lagged else 2
    if lagged:
        for i in (YA, YB, YS):
            lin[i] = -1.0 / k[K_SENSOR_TAU]  # dy/dt = (p - y)/tau: exactly linear in y
            _weights(h * lin[i], h, coef, i)
    spool = k[K_SPOOL_ON] > 0.5
    half = valve.spool_propagator(k[K_WN], k[K_ZETA], 0.5 * h)
    full = valve.spool_propagator(k[K_WN], k[K_ZETA], h)
    for _ in range(steps):
        derivative(y, u_a, u_b, k, n, fy)
        # L of each port: the slope of its pressure's derivative through its valve's flows
        port_a, slope_a, port_b, slope_b = port_slopes_per_s(y, u_a, u_b, k, n, PORT_DIFFERENCE)
        for port, slope in ((port_a, slope_a), (port_b, slope_b)):
            lin[port] = min(0.0, slope)  # only a relaxing mode is taken out
            _weights(h * lin[port], h, coef, port)
        if spool:
            sa_half, wa_half = valve.spool_after(half, y[SA], y[SA + 1], u_a)
            sb_half, wb_half = valve.spool_after(half, y[SB], y[SB + 1], u_b)
            sa_end, wa_end = valve.spool_after(full, y[SA], y[SA + 1], u_a)
            sb_end, wb_end = valve.spool_after(full, y[SB], y[SB + 1], u_b)
        # stage a: y + h/2 f(y) where L = 0
        for i in range(size):
            a[i] = y[i] + 0.5 * h * fy[i]
        for j in range(n_stiff):
            i = stiff[j]
            fy[i] -= lin[i] * y[i]  # N(y)
            a[i] = coef[1, i] * y[i] + coef[2, i] * fy[i]
        if spool:
            a[SA], a[SA + 1], a[SB], a[SB + 1] = sa_half, wa_half, sb_half, wb_half
        derivative(a, u_a, u_b, k, n, fa)
        # stage b: y + h/2 f(a)
        for i in range(size):
            b[i] = y[i] + 0.5 * h * fa[i]
        for j in range(n_stiff):
            i = stiff[j]
            fa[i] -= lin[i] * a[i]
            b[i] = coef[1, i] * y[i] + coef[2, i] * fa[i]
        if spool:
            b[SA], b[SA + 1], b[SB], b[SB + 1] = sa_half, wa_half, sb_half, wb_half
        derivative(b, u_a, u_b, k, n, fb)
        # stage c: y + h f(b)
        for i in range(size):
            c[i] = y[i] + h * fb[i]
        for j in range(n_stiff):
            i = stiff[j]
            fb[i] -= lin[i] * b[i]
            c[i] = coef[1, i] * a[i] + coef[2, i] * (2.0 * fb[i] - fy[i])
        if spool:
            c[SA], c[SA + 1], c[SB], c[SB + 1] = sa_end, wa_end, sb_end, wb_end
        derivative(c, u_a, u_b, k, n, fc)
        # the step: RK4's weights where L = 0
        for j in range(n_stiff):  # into b (no longer needed) while y is the step's start
            i = stiff[j]
            fc[i] -= lin[i] * c[i]
            b[i] = coef[0, i] * y[i] + h * (coef[3, i] * fy[i] + 2.0 * coef[4, i] * (fa[i] + fb[i])
                                            + coef[5, i] * fc[i])
        for i in range(size):
            y[i] += h / 6.0 * (fy[i] + 2.0 * fa[i] + 2.0 * fb[i] + fc[i])
        for j in range(n_stiff):
            y[stiff[j]] = b[stiff[j]]

        if spool:
            y[SA], y[SA + 1], y[SB], y[SB + 1] = sa_end, wa_end, sb_end, wb_end
        _clamp_spools(y, k)


# --- the step -----------------------------------------------------------------------------
RK4_STABILITY_LIMIT = 2.78
"""|h lambda| at the edge of classical RK4's stability region on the negative real axis (2.785)."""
STEP_SAFETY = 0.8
"""Share of the stability limit the automatic step uses."""
MAX_AUTO_STEP_S = {'rk4': 1e-4, 'exponential': 2e-4}
"""Upper bound of the automatic step, for accuracy, against Radau over 40 ms of reference-scenario
conditions (tests): RK4 at its 52 µs, chamber pressures within 0.2 Pa while the carriage slides and
1.9 Pa across a reversal (the stick band of friction is not smooth); exponential at 200 µs, within
2.6 Pa throughout."""
SOLVED_EXACTLY = {'rk4': (), 'exponential': ('valve port', 'sensor lag', 'spool')}
"""Modes of :func:`modes_per_s` an integrator does not have to resolve for stability."""


def modes_per_s(p: PlantParams) -> dict[str, float]:
    """|lambda| [1/s] of the rig's fast linearised modes, from the parameters alone.

    The stiffest is almost always the valve port in the laminar tail of the flow law: with the
    port pressure within (1 - lambda) of the upstream one, q = c_d A C_ch psi(lambda) (p_up - p) /
    (sqrt(T) (1 - lambda)), so the node of volume V_n relaxes at R T / V_n * dq/dp. The others:
    the tube's highest acoustic mode 2 c / l, the spool (omega_n max(1, 2 zeta)), the end stop
    (sqrt(k/m) and c/m), the sensor lag 1/tau and the stick law's time constant.
    """
    r, t = p.gas_constant_j_per_kg_k, p.ambient_temperature_k
    lam, b = p.valve_laminar_ratio, p.valve_critical_ratio
    z = (lam - b) / (1.0 - b)
    psi_lam = math.sqrt(max(0.0, 1.0 - z * z))
    cd = abs(p.valve_cd_at_zero_ratio + p.valve_cd_slope * lam)  # C_d in the tail, p_r >= lambda
    c_ch = gas.choked_flow_constant(r, p.heat_capacity_ratio)
    area = (p.valve_max_area_m2 + p.valve_leak_area_m2) * p.valve_area_scale
    slope = cd * area * c_ch * psi_lam / (math.sqrt(t) * (1.0 - lam))  # dq/dp [kg/(s Pa)]
    node_m3 = (p.valve_port_volume_m3 + p.tube_volume_m3 / p.tube_segments) if p.tube_enabled else p.dead_volume_m3
    kap = p.heat_capacity_ratio if p.tube_enabled else 1.0  # a tube node is compressed adiabatically
    modes = {'valve port': kap * r * t / node_m3 * slope,
             'end stop': math.sqrt(p.end_stop_stiffness_n_per_m / p.moving_mass_kg)
             + p.end_stop_damping_ns_per_m / p.moving_mass_kg}
    if p.tube_enabled:
        modes['tube'] = 2.0 * tube.wave_speed_m_per_s(r, kap, t) * p.tube_segments / p.tube_length_m
    if p.valve_dynamics_enabled:
        modes['spool'] = 2.0 * math.pi * p.valve_bandwidth_hz * max(1.0, 2.0 * p.valve_damping_ratio)
    if p.sensor_lag_enabled:
        modes['sensor lag'] = 1.0 / p.pressure_sensor_lag_s
    if p.friction_enabled:
        modes['stick'] = 1.0 / piston.STICK_TIME_CONSTANT_S
    return modes


def fastest_mode_per_s(p: PlantParams) -> float:
    """|lambda| [1/s] of the fastest mode ``p.integrator`` resolves explicitly (:func:`modes_per_s`)."""
    exact = SOLVED_EXACTLY[p.integrator]
    return max(rate for name, rate in modes_per_s(p).items() if name not in exact)


def stable_step_s(p: PlantParams) -> float:
    """The step the plant uses: ``integration_step_s`` if set, else STEP_SAFETY of RK4's stability
    limit for :func:`fastest_mode_per_s`, at most MAX_AUTO_STEP_S of the integrator."""
    if p.integration_step_s > 0.0:
        return p.integration_step_s
    return min(MAX_AUTO_STEP_S[p.integrator], STEP_SAFETY * RK4_STABILITY_LIMIT / fastest_mode_per_s(p))


def steps_per_period(p: PlantParams, period_s: float) -> int:
    """Steps in one control period: the fewest whose step does not exceed :func:`stable_step_s`."""
    return max(1, math.ceil(period_s / stable_step_s(p) - 1e-9))

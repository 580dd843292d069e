"""Physical parameters of the simulated rig (SI units, absolute pressures).

Defaults are estimates from public formulas and typical component data (DESIGN.md, "Plant
defaults"): a FESTO MPYE-5-1/8-HF class valve, a DGPIL-25-500 rodless cylinder, 1 m of 4 mm
tube. The rig's real values differ; adaptation and off-line fitting exist for that. Every
effect that makes the controller's model wrong can be switched off (the ``*_enabled`` flags).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from plant_sim.param_spec import ParameterError, param, validate


@dataclass(frozen=True)
class PlantParams:
    """Everything the plant simulator needs; see each field's metadata for unit and range."""

    # ambient and gas
    ambient_pressure_pa: float = param(101325.0, unit='Pa', lo=5e4, hi=1.2e5, doc='ambient (exhaust) pressure')
    ambient_temperature_k: float = param(293.15, unit='K', lo=200.0, hi=400.0,
                                         doc='ambient, supply and wall temperature')
    gas_constant_j_per_kg_k: float = param(287.0, unit='J/(kg K)', lo=100.0, hi=1000.0, doc='specific gas constant')
    heat_capacity_ratio: float = param(1.4, unit='1', lo=1.0, hi=1.7, lo_open=True, doc='k = cp/cv')
    # supply: regulator -> line restriction -> reservoir -> both valves
    supply_pressure_pa: float = param(551325.0, unit='Pa', lo=1.5e5, hi=1.1e6,
                                      doc='regulator set pressure, absolute')
    supply_line_area_m2: float = param(3.0e-5, unit='m^2', lo=1e-7, hi=1e-3,
                                       doc='effective area of the regulator and line feeding the reservoir')
    supply_reservoir_volume_m3: float = param(1.0e-3, unit='m^3', lo=1e-5, hi=1.0,
                                              doc='volume between regulator and valves')
    supply_droop_enabled: bool = param(True, unit='', doc='supply pressure droops under flow')
    # valves (both identical)
    valve_max_area_m2: float = param(1.4e-5, unit='m^2', lo=1e-7, hi=1e-3, doc='effective area fully open')
    valve_leak_area_m2: float = param(1.2e-7, unit='m^2', lo=0.0, hi=1e-5, doc='leakage area at closed centre')
    valve_area_scale: float = param(1.0, unit='1', lo=0.1, hi=5.0,
                                    doc="real valve area over nominal (the controller is not told)")
    valve_dead_band_v: float = param(0.15, unit='V', lo=0.0, hi=1.0, doc='half width of the closed centre')
    valve_hysteresis_v: float = param(0.04, unit='V', lo=0.0, hi=0.5, doc='spool hysteresis (backlash width)')
    valve_hysteresis_enabled: bool = param(True, unit='', doc='spool hysteresis on')
    valve_bandwidth_hz: float = param(100.0, unit='Hz', lo=1.0, hi=1000.0, doc='spool natural frequency')
    valve_damping_ratio: float = param(0.7, unit='1', lo=0.05, hi=5.0, doc='spool damping ratio')
    valve_dynamics_enabled: bool = param(True, unit='', doc='second-order spool dynamics on')
    valve_leakage_enabled: bool = param(True, unit='', doc='leakage across the closed centre on')
    valve_critical_ratio: float = param(0.30, unit='1', lo=0.0, hi=0.99, doc='ISO 6358 critical pressure ratio b')
    valve_laminar_ratio: float = param(0.999, unit='1', lo=0.5, hi=0.99999,
                                       doc='pressure ratio where the laminar tail starts')
    valve_cd_at_zero_ratio: float = param(1.0, unit='1', lo=0.1, hi=2.0,
                                          doc='discharge coefficient c_d0 (C_d = c_d0 + c_d1 p_r)')
    valve_cd_slope: float = param(-0.15, unit='1', lo=-1.0, hi=1.0, doc='discharge coefficient slope c_d1')
    # cylinder and carriage
    bore_m: float = param(0.025, unit='m', lo=0.005, hi=0.2, doc='piston bore')
    stroke_m: float = param(0.5, unit='m', lo=0.01, hi=5.0, doc='stroke')
    dead_volume_m3: float = param(1.5e-5, unit='m^3', lo=1e-7, hi=1e-2, lo_open=True,
                                  doc='dead volume of each chamber at its end stop')
    moving_mass_kg: float = param(1.5, unit='kg', lo=0.01, hi=500.0, doc='carriage and load mass')
    coulomb_friction_n: float = param(20.0, unit='N', lo=0.0, hi=5000.0, doc='Coulomb friction')
    static_friction_n: float = param(30.0, unit='N', lo=0.0, hi=5000.0, doc='static (breakaway) friction')
    stribeck_velocity_m_per_s: float = param(0.01, unit='m/s', lo=1e-5, hi=1.0, doc='Stribeck velocity')
    viscous_friction_ns_per_m: float = param(60.0, unit='N s/m', lo=0.0, hi=1e5, doc='viscous friction')
    stick_velocity_m_per_s: float = param(1e-4, unit='m/s', lo=1e-7, hi=1e-2, doc='Karnopp stick band')
    friction_enabled: bool = param(True, unit='', doc='Coulomb, static and Stribeck friction on')
    end_stop_stiffness_n_per_m: float = param(5e6, unit='N/m', lo=1e3, hi=1e8, doc='end stop stiffness')
    end_stop_damping_ns_per_m: float = param(3000.0, unit='N s/m', lo=0.0, hi=1e6, doc='end stop damping')
    initial_position_m: float = param(0.0, unit='m', lo=0.0, hi=5.0, doc='carriage start position')
    initial_pressure_a_pa: float = param(101325.0, unit='Pa', lo=1e4, hi=1.2e6, doc='chamber A start pressure')
    initial_pressure_b_pa: float | None = param(None, unit='Pa', lo=1e4, hi=1.2e6,
                                                doc='chamber B start pressure; empty: the reference at t = 0')
    # tubes between valve and chamber (one per chamber)
    tube_length_m: float = param(1.0, unit='m', lo=0.01, hi=20.0, doc='tube length valve to chamber')
    tube_inner_diameter_m: float = param(0.004, unit='m', lo=0.001, hi=0.05, doc='tube inner diameter')
    tube_segments: int = param(4, unit='1', lo=1, hi=40, doc='lumped segments of the line model')
    valve_port_volume_m3: float = param(1e-6, unit='m^3', lo=1e-9, hi=1e-3, doc='volume of the valve port')
    air_viscosity_pa_s: float = param(1.81e-5, unit='Pa s', lo=1e-6, hi=1e-3, doc='dynamic viscosity of air')
    tube_enabled: bool = param(True, unit='', doc='tube delay and pressure loss on (off: valve at the chamber)')
    tube_nusselt_number: float = param(3.66, unit='1', lo=0.0, hi=1e3,
                                       doc='Nusselt number gas to tube wall (3.66: laminar, fully developed)')
    gas_thermal_conductivity_w_per_m_k: float = param(0.0259, unit='W/(m K)', lo=1e-3, hi=1.0,
                                                      doc='thermal conductivity of the gas (air at 293 K)')
    # thermal
    wall_heat_transfer_w_per_m2_k: float = param(20.0, unit='W/(m^2 K)', lo=0.0, hi=1e4,
                                                 doc='film coefficient gas to wall (wall at ambient)')
    heat_transfer_enabled: bool = param(True, unit='', doc='heat exchange with the wall (off: adiabatic)')
    # sensors
    pressure_noise_std_pa: float = param(500.0, unit='Pa', lo=0.0, hi=1e5, doc='pressure sensor noise std')
    pressure_sensor_range_pa: float = param(1.0e6, unit='Pa', lo=1e4, hi=1e8, doc='gauge full scale')
    pressure_sensor_bits: int = param(16, unit='bit', lo=1, hi=32, doc='converter resolution')
    pressure_sensor_lag_s: float = param(2e-4, unit='s', lo=1e-6, hi=0.1, doc='sensor first-order lag')
    sensor_noise_enabled: bool = param(True, unit='', doc='sensor noise on')
    sensor_quantisation_enabled: bool = param(True, unit='', doc='sensor quantisation on')
    sensor_lag_enabled: bool = param(True, unit='', doc='sensor lag on')
    position_noise_std_m: float = param(5e-6, unit='m', lo=0.0, hi=0.01, doc='position sensor noise std')
    velocity_noise_std_m_per_s: float = param(1e-3, unit='m/s', lo=0.0, hi=1.0, doc='reported velocity noise std')
    # integration
    integrator: str = param('exponential', unit='',
                            doc='rk4 | exponential: classical RK4, or RK4 with the valve ports, sensor lags and '
                                'spools solved exactly (plant_sim.integrators)')
    integration_step_s: float = param(0.0, unit='s', lo=0.0, hi=1e-3,
                                      doc='fixed step of the plant; 0: the largest step the integrator keeps stable '
                                          'and accurate, at most 0.1 ms (rk4) or 0.2 ms (exponential) '
                                          '(integrators.stable_step_s)')

    def __post_init__(self) -> None:
        validate(self, 'PlantParams')
        if self.integrator not in ('rk4', 'exponential'):
            msg = f'PlantParams: integrator {self.integrator!r} is not one of rk4, exponential.'
            raise ParameterError(msg)
        if self.static_friction_n < self.coulomb_friction_n:
            msg = (f'static_friction_n = {self.static_friction_n:g} N is below coulomb_friction_n = '
                   f'{self.coulomb_friction_n:g} N; static friction must be at least the Coulomb level.')
            raise ParameterError(msg)
        if self.initial_position_m > self.stroke_m:
            msg = f'initial_position_m = {self.initial_position_m:g} m lies beyond stroke_m = {self.stroke_m:g} m.'
            raise ParameterError(msg)

    @property
    def piston_area_m2(self) -> float:
        """Piston area, the same on both sides of a rodless cylinder [m^2]."""
        return math.pi * self.bore_m**2 / 4.0

    @property
    def tube_volume_m3(self) -> float:
        """Inner volume of one tube [m^3]."""
        return math.pi * self.tube_inner_diameter_m**2 / 4.0 * self.tube_length_m

# Closed-loop point-to-point motion of the carriage: from rest at 0.05 m to 0.25, 0.10, 0.40 and back
# to 0.05 m, each move at most 0.5 m/s and 5 m/s^2 (jerk at most 100 m/s^3), a 1 s dwell after each;
# chamber B tracks the sine of sine_moving underneath. The reference plant of Section 4 (1.5 kg).
# Absolute pressures, SI units.
name: motion_points
duration: 8.0
control_rate: 1000.0
seed: 1
plant:
  supply_pressure_pa: 551325.0
  ambient_temperature_k: 293.15
  bore_m: 0.025
  stroke_m: 0.5
  dead_volume_m3: 1.5e-5
  moving_mass_kg: 1.5
  coulomb_friction_n: 20.0
  viscous_friction_ns_per_m: 60.0
  valve_area_scale: 1.0
  valve_bandwidth_hz: 100.0
  pressure_noise_std_pa: 500.0
  position_noise_std_m: 5.0e-6
  initial_position_m: 0.05
  initial_pressure_a_pa: 300000.0
reference:
  type: sine
  offset_pa: 300000.0
  amplitude_pa: 50000.0
  frequency_hz: 0.5
  start_s: 1.0
motion:
  type: points
  start_s: 1.0
  jerk_m_per_s3: 100.0
  moves:
    - {target_m: 0.25, speed_m_per_s: 0.5, acceleration_m_per_s2: 5.0, dwell_s: 1.0}
    - {target_m: 0.10, speed_m_per_s: 0.5, acceleration_m_per_s2: 5.0, dwell_s: 1.0}
    - {target_m: 0.40, speed_m_per_s: 0.5, acceleration_m_per_s2: 5.0, dwell_s: 1.0}
    - {target_m: 0.05, speed_m_per_s: 0.5, acceleration_m_per_s2: 5.0, dwell_s: 1.0}
  min_position_m: 0.01
  max_position_m: 0.49
metrics:
  start_s: 0.5

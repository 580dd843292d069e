# Closed-loop motion of the carriage: from rest at 0.15 m, x_d = 0.15 + 0.1 sin(2 pi 0.5 (t - 1)) m
# from 1 s, its amplitude rising smoothly over the first half period; chamber B held at 300 kPa.
# The reference plant of Section 4 (1.5 kg). Absolute pressures, SI units.
name: motion_sine
duration: 10.0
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
  initial_position_m: 0.15
  initial_pressure_a_pa: 300000.0
reference:
  type: constant
  pressure_pa: 300000.0
motion:
  type: sine
  offset_m: 0.15
  amplitude_m: 0.1
  frequency_hz: 0.5
  start_s: 1.0
  ramp_s: 1.0
  min_position_m: 0.01
  max_position_m: 0.49
metrics:
  start_s: 0.5

# A 1 Hz sine of 75 kPa amplitude about 275 kPa (peak demanded rate 0.47 MPa/s, three times the
# sine reference scenario's), starting at 0.5 s; the carriage moves from 2 s.
# One of the three faster references the tuning family adds to the reference scenarios, on their plant; absolute pressures, SI units.
name: fast_sine
duration: 5.0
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
  initial_position_m: 0.0
reference:
  type: sine
  offset_pa: 275000.0
  amplitude_pa: 75000.0
  frequency_hz: 1.0
  start_s: 0.5
motion:
  type: back_and_forth
  start_s: 2.0
  end_s: 4.5
  travel_m: 0.2
metrics:
  start_s: 0.2

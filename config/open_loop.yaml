# Valve A open loop session parameters (the code defaults: today's open-loop motion).
open_loop_node:
  ros__parameters:
    pressure_pull_per_s: 10.0  # [1/s] k_a: how fast p_a is pulled toward p_ad; small, so the volume-flow feed-forward dominates
kalman_node:
  ros__parameters:
    chamber_a_process_noise_pa_per_s2: 3000000.0  # [Pa/s^2] chamber A's filter: std of its white second derivative (with chamber_a_model_input, of the model's rate error)
    chamber_a_model_input: false  # [] chamber A's filter predicts with the model's rate for valve A's applied voltage, as chamber B's with model_input
    position_noise_m: 5e-06  # [m] the carriage's filter: std of the position sensor's noise
    velocity_noise_m_per_s: 0.001  # [m/s] the carriage's filter: std of the reported velocity's noise
    jerk_noise_m_per_s3: 100.0  # [m/s^3] the carriage's filter: std of its white jerk (how fast it lets the acceleration change)

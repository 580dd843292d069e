# MOTION_PID session parameters of pneumatic_arc 0.5.0 (ROS 2 parameter file).
# Values not searched by the commands below are kept from the file it read.
# tuned motion_pid, first: pneumatic-arc tune config/scenarios/motion_sine.yaml config/scenarios/motion_points.yaml --controller motion_pid --budget 1600 --jobs 1 --config config/motion_pid.yaml --storage motion_pid.journal  (cost 3.0013; CMA-ES from the code defaults)
# tuned motion_pid, then: pneumatic-arc tune config/scenarios/motion_sine.yaml config/scenarios/motion_points.yaml --controller motion_pid --budget 200 --jobs 1 --sampler compass --from-config --config config/motion_pid.yaml  (cost 2.8278)
motion_pid_node:
  ros__parameters:
    p_v_per_mm: 0.392606  # [V/mm] position feedback P
    i_v_per_mm_s: 1.07176  # [V/(mm s)] integral gain
    d_v_s_per_mm: 0.0232422  # [V s/mm] velocity feedback V
    a_v_s2_per_mm: 0.000161275  # [V s^2/mm] acceleration feedback A
    velocity_feedforward_v_s_per_m: 2.33363  # [V s/m] F_v: v_d feed-forward
    acceleration_feedforward_v_s2_per_m: 0.294223  # [V s^2/m] F_a: a_d feed-forward
    friction_feedforward_v: 0.044596  # [V] F_c: the Coulomb friction fed forward, F_c tanh(v_d / v_t)
    friction_smoothing_m_per_s: 0.00152246  # [m/s] v_t of tanh(v_f / v_t)
    static_feedforward_v: 0.00909435  # [V] F_s: the static friction's excess fed forward while the carriage is slow
    friction_lead_s: 0.000683861  # [s] tau_f: the friction fed forward on v_d + tau_f a_d (its sign turns ahead)
    stribeck_velocity_m_per_s: 0.0106666  # [m/s] v_s: the static excess fed forward as e^-(v/v_s)^2 of the estimated velocity
    derivative_filter_time_constant_s: 0.00141086  # [s] low-pass on the estimated velocity's and acceleration's errors (0: none)
    dead_band_v: 0.0173395  # [V] d: the valve's dead band jumped (0: none)
    dead_band_smoothing_v: 0.02  # [V] d_s of the jump tanh((u - u_bias)/d_s)
    i_clamp_max: 3.0  # [V] upper limit of the integral term
    i_clamp_min: -3.0  # [V] lower limit of the integral term
    u_clamp_max: 10.0  # [V] upper output limit
    u_clamp_min: 0.0  # [V] lower output limit
    u_bias_v: 5.0  # [V] output at zero error (the closed centre)
    antiwindup_strategy: 'back_calculation'  # [] none | back_calculation | conditional_integration
    tracking_time_constant: 0.05  # [s] T_t of back-calculation
    complete_band_m: 2e-05  # [m] motion complete: the estimated position stays within this of the reference at rest
    complete_time_s: 0.05  # [s] motion complete: the position has stayed within complete_band_m for this long
    rest_dead_zone_m: 2.5732e-06  # [m] at rest, errors within this are not integrated (0: always integrated)
    rest_friction_band_m: 2.28714e-05  # [m] at rest the friction is compensated toward the target, tanh(-e / this) (0: not at rest)
    valve_hysteresis_v: 0.0416  # [V] width of the spool's play, measured by identify-valve: the command is its inverse (0: sent unchanged, a static valve)
    valve_play_reversal_v: 0.0693145  # [V] the inverse of the play changes side once the voltage wanted has reversed by more than this, plus the noise part (0 and no noise part: at every reversal)
    valve_play_decision_time_constant_s: 0.00125152  # [s] the inverse of the play decides a reversal on the voltage wanted low-passed with this time constant (0: on the voltage itself)
    valve_play_reversal_noise_ratio: 3.16228  # [1] the reversal grows by this times the mean change of the voltage wanted from one period to the next (its noise; 0: a fixed reversal)
    valve_play_noise_time_constant_s: 0.1  # [s] the mean change of the voltage wanted (the reversal's noise part) is taken over about this time
kalman_node:
  ros__parameters:
    chamber_a_process_noise_pa_per_s2: 3000000.0  # [Pa/s^2] chamber A's filter: std of its white second derivative (with chamber_a_model_input, of the model's rate error)
    chamber_a_model_input: false  # [] chamber A's filter predicts with the model's rate for valve A's applied voltage, as chamber B's with model_input
    position_noise_m: 5e-06  # [m] the carriage's filter: std of the position sensor's noise
    velocity_noise_m_per_s: 0.001  # [m/s] the carriage's filter: std of the reported velocity's noise
    jerk_noise_m_per_s3: 773.807  # [m/s^3] the carriage's filter: std of its white jerk (how fast it lets the acceleration change)

# PID session parameters of pneumatic_arc 0.4.0 (ROS 2 parameter file).
# Values not searched by the command below are kept from the file it read.
# tuned pid: pneumatic-arc tune config/scenarios/step_moving.yaml config/scenarios/sine_moving.yaml config/scenarios/family/fast_sine.yaml config/scenarios/family/fast_rising_step.yaml config/scenarios/family/fast_falling_step.yaml --controller pid --budget 200 --jobs 2 --sampler compass --from-config --config config/pid.yaml --plant-variant valve_area_scale=0.75,supply_pressure_pa=4.5e5,moving_mass_kg=3,ambient_temperature_k=283,coulomb_friction_n=40,static_friction_n=60,pressure_noise_std_pa=1000 --plant-variant valve_area_scale=1.25,supply_pressure_pa=7e5,moving_mass_kg=1,ambient_temperature_k=313,coulomb_friction_n=10,pressure_noise_std_pa=250 --weight config/scenarios/step_moving.yaml=6.5 --weight config/scenarios/sine_moving.yaml=6.5  (cost 1.2116)
pid_node:
  ros__parameters:
    p: 0.0931419  # [V/kPa] proportional gain
    i: 3.59231  # [V/(kPa s)] integral gain
    i_small_error_ratio: 1.0  # [1] I integrates the error at this fraction of its rate while |e| << the error scale (1: the plain integrator; docs/equations.md)
    i_error_scale_pa: 1000.0  # [Pa] I integrates at its full rate once |e| exceeds this
    d: 0.00133942  # [V s/kPa] derivative gain
    derivative_filter_time_constant_s: 0.00225325  # [s] low-pass on the error before differentiation
    i_clamp_max: 5.0  # [V] upper limit of the integral term
    i_clamp_min: -5.0  # [V] lower limit of the integral term
    u_clamp_max: 10.0  # [V] upper output limit
    u_clamp_min: 0.0  # [V] lower output limit
    u_bias_v: 5.0  # [V] output at zero error (the closed centre)
    antiwindup_strategy: 'back_calculation'  # [] none | back_calculation | conditional_integration
    tracking_time_constant: 0.05  # [s] T_t of back-calculation
    use_estimate: true  # [] act on the Kalman estimate (true) or the raw pressure
    valve_hysteresis_v: 0.0  # [V] width of the spool's play, measured by identify-valve: the command is its inverse (0: sent unchanged, a static valve)
    valve_play_reversal_v: 0.0  # [V] the inverse of the play changes side once the voltage wanted has reversed by more than this, plus the noise part (0 and no noise part: at every reversal)
kalman_node:
  ros__parameters:
    process_noise_pa_per_s2: 1318360.0  # [Pa/s^2] std of the white second derivative w (Q = std^2)
    measurement_noise_pa: 500.0  # [Pa] std of the sensor noise v (R = std^2)
    initial_pressure_std_pa: 5000.0  # [Pa] std of the first estimate of p
    initial_rate_std_pa_per_s: 100000.0  # [Pa/s] std of the first estimate of dp/dt
    plausible_min_pa: 1000.0  # [Pa] a reading below this (absolute: near vacuum) is a sensor fault: skipped
    plausible_max_pa: 10000000.0  # [Pa] a reading above this, below plausible_min_pa, or not finite is a sensor fault: skipped (predict only)

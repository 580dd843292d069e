# Controller parameters of pneumatic_arc 0.1.0 (ROS 2 parameter file).
# Every value not listed under "tuned" is the dataclass default.
# tuned arc: pneumatic-arc tune config/scenarios/step_moving.yaml config/scenarios/sine_moving.yaml --controller arc --budget 60 --jobs 2  (cost 0.4271)
# tuned pid: pneumatic-arc tune config/scenarios/step_moving.yaml config/scenarios/sine_moving.yaml --controller pid --budget 60 --jobs 2  (cost 0.8263)
arc_node:
  ros__parameters:
    k_p_per_s: 24.82290961156089  # [1/s] linear robust feedback gain k_p, Eq. (11)
    k_s1_pa_per_s: 9444.782354048824  # [Pa/s] nonlinear robust feedback gain k_s1, Eq. (12)
    eta_pa: 1912.2573092327975  # [Pa] boundary layer eta, Eq. (12)
    gamma_d_per_s: 792.8774243243533  # [1/s^2] adaptation rate Gamma_1 of d_p0_hat, Eq. (16)
    d_p0_max_pa_per_s: 300000.0  # [Pa/s] projection bound |d_p0_hat| <= this, Eq. (16)
    adapt_cq: true  # [] estimate C_q on line (Step 2)
    cq_initial: '1.0 0.0 0.0'  # [1] a0 a1 a2 of C_q at start, both paths, Eq. (4)
    cq_lower: '0.6 -0.5 -0.5'  # [1] projection lower bounds of a0 a1 a2
    cq_upper: '1.4 0.5 0.5'  # [1] projection upper bounds of a0 a1 a2
    rls_initial_gain: 0.001  # [1] Gamma_2(0) = this * I (regression scaled by 1e6 Pa/s)
    rls_forgetting_per_s: 0.2  # [1/s] forgetting factor alpha_2, Eq. (22)
    rls_normalisation: 1.0  # [1] nu of Eq. (21)-(22)
    rls_gain_limit: 0.01  # [1] no forgetting while trace(Gamma_2) exceeds this
    rls_filter_time_constant_s: 0.02  # [s] tau of the regression filter 1/(tau s + 1)
pid_node:
  ros__parameters:
    p: 0.12489240494066253  # [V/kPa] proportional gain
    i: 4.031531201925267  # [V/(kPa s)] integral gain
    d: 0.00045952570017569923  # [V s/kPa] derivative gain
    derivative_filter_time_constant_s: 0.0012791203553003002  # [s] low-pass on the error before differentiation
    i_clamp_max: 5.0  # [V] upper limit of the integral term
    i_clamp_min: -5.0  # [V] lower limit of the integral term
    u_clamp_max: 10.0  # [V] upper output limit
    u_clamp_min: 0.0  # [V] lower output limit
    u_bias_v: 5.0  # [V] output at zero error (the closed centre)
    antiwindup_strategy: 'back_calculation'  # [] none | back_calculation | conditional_integration
    tracking_time_constant: 0.05  # [s] T_t of back-calculation
    use_estimate: true  # [] act on the Kalman estimate (true) or the raw pressure
kalman_node:
  ros__parameters:
    process_noise_pa_per_s2: 3000000.0  # [Pa/s^2] std of the white second derivative w (Q = std^2)
    measurement_noise_pa: 500.0  # [Pa] std of the sensor noise v (R = std^2)
    initial_pressure_std_pa: 5000.0  # [Pa] std of the first estimate of p
    initial_rate_std_pa_per_s: 100000.0  # [Pa/s] std of the first estimate of dp/dt

# ARC session parameters of pneumatic_arc 0.4.0 (ROS 2 parameter file).
# Values not searched by the command below are kept from the file it read.
# tuned arc: pneumatic-arc tune config/scenarios/step_moving.yaml config/scenarios/sine_moving.yaml config/scenarios/family/fast_sine.yaml config/scenarios/family/fast_rising_step.yaml config/scenarios/family/fast_falling_step.yaml --controller arc --budget 200 --jobs 2 --sampler compass --from-config --config config/arc.yaml --plant-variant valve_area_scale=0.75,supply_pressure_pa=4.5e5,moving_mass_kg=3,ambient_temperature_k=283,coulomb_friction_n=40,static_friction_n=60,pressure_noise_std_pa=1000 --plant-variant valve_area_scale=1.25,supply_pressure_pa=7e5,moving_mass_kg=1,ambient_temperature_k=313,coulomb_friction_n=10,pressure_noise_std_pa=250 --weight config/scenarios/step_moving.yaml=6.5 --weight config/scenarios/sine_moving.yaml=6.5  (cost 0.5871)
arc_node:
  ros__parameters:
    k_p_per_s: 14.8844  # [1/s] linear robust feedback gain k_p, Eq. (11)
    k_s1_pa_per_s: 5183.21  # [Pa/s] nonlinear robust feedback gain k_s1, Eq. (12)
    eta_pa: 5624.98  # [Pa] boundary layer eta, Eq. (12)
    gamma_d_per_s: 2634.55  # [1/s^2] adaptation rate Gamma_1 of d_p0_hat, Eq. (16)
    gamma_d_small_error_ratio: 0.251189  # [1] d_p0_hat integrates the error at this fraction of its rate while |e| << the error scale (1: the plain integrator; docs/equations.md)
    gamma_d_error_scale_pa: 1000.0  # [Pa] d_p0_hat integrates at its full rate once |e| exceeds this
    flow_error_bound: 0.353381  # [1] bound delta on the relative error of the delivered flow: the robust gain grows by delta/(1-delta) |dp/dt of q_mda| (docs/equations.md)
    feedforward_lead_s: 0.00275319  # [s] q_mda takes dp_bd/dt this far ahead (rounded to periods): leads the lag of spool, sensor and filter (docs/equations.md)
    valve_hysteresis_v: 0.0416  # [V] width of the spool's play, measured by identify-valve: the command is its inverse (0: sent unchanged, a static valve)
    valve_play_reversal_v: 0.00158489  # [V] the inverse of the play changes side once the voltage wanted has reversed by more than this, plus the noise part (0 and no noise part: at every reversal)
    valve_play_decision_time_constant_s: 0.000251189  # [s] the inverse of the play decides a reversal on the voltage wanted low-passed with this time constant (0: on the voltage itself)
    valve_play_reversal_noise_ratio: 3.16228  # [1] the reversal grows by this times the mean change of the voltage wanted from one period to the next (its noise; 0: a fixed reversal)
    valve_play_noise_time_constant_s: 0.1  # [s] the mean change of the voltage wanted (the reversal's noise part) is taken over about this time
    d_p0_max_pa_per_s: 300000.0  # [Pa/s] projection bound |d_p0_hat| <= this, Eq. (16)
    adapt_cq: true  # [] estimate C_q on line (Step 2)
    cq_initial: '1.0 0.0 0.0'  # [1] a0 a1 a2 of C_q at start, both paths, Eq. (4)
    cq_lower: '0.6 -0.5 -0.5'  # [1] projection lower bounds of a0 a1 a2
    cq_upper: '1.4 0.5 0.5'  # [1] projection upper bounds of a0 a1 a2
    rls_initial_gain: 10.0  # [1] Gamma_2(0) = this * I (regression scaled by 1e6 Pa/s)
    rls_forgetting_per_s: 0.2  # [1/s] forgetting factor alpha_2, Eq. (22)
    rls_normalisation: 1.0  # [1] nu of Eq. (21)-(22)
    rls_gain_limit: 100.0  # [1] no forgetting while trace(Gamma_2) exceeds this
    rls_filter_time_constant_s: 0.02  # [s] tau of the regression filter 1/(tau s + 1)
kalman_node:
  ros__parameters:
    process_noise_pa_per_s2: 23892300.0  # [Pa/s^2] std of the white second derivative w (Q = std^2)
    measurement_noise_pa: 500.0  # [Pa] std of the sensor noise v (R = std^2)
    initial_pressure_std_pa: 5000.0  # [Pa] std of the first estimate of p
    initial_rate_std_pa_per_s: 100000.0  # [Pa/s] std of the first estimate of dp/dt
    plausible_min_pa: 1000.0  # [Pa] a reading below this (absolute: near vacuum) is a sensor fault: skipped
    plausible_max_pa: 10000000.0  # [Pa] a reading above this, below plausible_min_pa, or not finite is a sensor fault: skipped (predict only)

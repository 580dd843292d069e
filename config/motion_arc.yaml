# MOTION_ARC session parameters of pneumatic_arc 0.5.0 (ROS 2 parameter file).
# Values not searched by the commands below are kept from the file it read.
# tuned motion_arc, first: pneumatic-arc tune config/scenarios/motion_sine.yaml config/scenarios/motion_points.yaml --controller motion_arc --budget 1600 --jobs 1 --config config/motion_arc.yaml --storage motion_arc.journal  (cost 0.7021; CMA-ES from the code defaults)
# tuned motion_arc, then: pneumatic-arc tune config/scenarios/motion_sine.yaml config/scenarios/motion_points.yaml --controller motion_arc --budget 200 --jobs 1 --sampler compass --from-config --config config/motion_arc.yaml  (cost 0.6399)
motion_arc_node:
  ros__parameters:
    position_gain_per_s: 46.2239  # [1/s] k1 of the sliding variable s = e' + k1 e
    sliding_gain_n_s_per_m: 46.7372  # [N s/m] linear robust feedback k_s on s
    robust_gain_n: 0.131118  # [N] robust term h: the bound of what the model misses
    boundary_layer_m_per_s: 0.0248056  # [m/s] boundary layer phi of sat(s/phi)
    coupling_pa_per_m: 8957510.0  # [Pa/m] backstepping's coupling k_c: the pressure rate asked for less k_c s
    friction_smoothing_m_per_s: 0.0137556  # [m/s] v_t of S(v) = tanh(v / v_t), the Coulomb friction's sign
    friction_lead_s: 0.00210683  # [s] tau_f: the friction compensated on v_d + tau_f a_d (its sign turns ahead)
    stribeck_velocity_m_per_s: 0.001  # [m/s] v_s: the static excess compensated as e^-(v/v_s)^2 of the estimated velocity
    mass_adaptation_kg_s2_per_m2: 0.0  # [kg s^2/m^2] Gamma of the moving mass's estimate
    viscous_adaptation_n_s2_per_m3: 0.0  # [N s^2/m^3] Gamma of the viscous friction's estimate
    coulomb_adaptation_n_per_m: 4.74317  # [N/m] Gamma of the Coulomb friction's estimate
    static_adaptation_n_per_m: 122.822  # [N/m] Gamma of the static friction's excess over Coulomb's
    load_adaptation_n_per_m: 11.7837  # [N/m] Gamma of the load's estimate (a lumped disturbance force)
    mass_min_kg: 0.1  # [kg] projection: lower bound of m
    mass_max_kg: 20.0  # [kg] projection: upper bound of m
    viscous_max_ns_per_m: 1000.0  # [N s/m] projection: upper bound of b (lower: 0)
    coulomb_max_n: 300.0  # [N] projection: upper bound of F_c (lower: 0)
    static_max_n: 300.0  # [N] projection: upper bound of F_s (lower: 0)
    load_max_n: 300.0  # [N] projection: |F_l| at most this
    pressure_lead_s: 0.00106842  # [s] chamber A's pressure loop tracks p_ad + lead p_ad': leads the lag of spool, tube and filter
    complete_band_m: 2e-05  # [m] motion complete: the estimated position stays within this of the reference at rest
    complete_time_s: 0.05  # [s] motion complete: the position has stayed within complete_band_m for this long
    rest_dead_zone_m: 5.12905e-05  # [m] at rest, errors within this are not integrated (0: always integrated)
    rest_friction_band_m: 0.000386565  # [m] at rest the friction is compensated toward the target, tanh(-e / this) (0: not at rest)
    pressure_k_p_per_s: 5.09555  # [1/s] chamber A's pressure loop: linear robust feedback gain k_p, Eq. (11)
    pressure_k_s1_pa_per_s: 913.941  # [Pa/s] chamber A's pressure loop: nonlinear robust feedback gain k_s1, Eq. (12)
    pressure_eta_pa: 438.154  # [Pa] chamber A's pressure loop: boundary layer eta, Eq. (12)
    pressure_gamma_d_per_s: 1388.88  # [1/s^2] chamber A's pressure loop: adaptation rate Gamma_1 of d_p0_hat, Eq. (16)
    pressure_gamma_d_small_error_ratio: 1.0  # [1] chamber A's pressure loop: d_p0_hat integrates the error at this fraction of its rate while |e| << the error scale (1: the plain integrator; docs/equations.md)
    pressure_gamma_d_error_scale_pa: 1000.0  # [Pa] chamber A's pressure loop: d_p0_hat integrates at its full rate once |e| exceeds this
    pressure_flow_error_bound: 0.0510081  # [1] chamber A's pressure loop: bound delta on the relative error of the delivered flow: the robust gain grows by delta/(1-delta) |dp/dt of q_mda| (docs/equations.md)
    pressure_d_p0_max_pa_per_s: 300000.0  # [Pa/s] chamber A's pressure loop: projection bound |d_p0_hat| <= this, Eq. (16)
    pressure_adapt_cq: true  # [] chamber A's pressure loop: estimate C_q on line (Step 2)
    pressure_cq_initial: '1.0 0.0 0.0'  # [1] chamber A's pressure loop: a0 a1 a2 of C_q at start, both paths, Eq. (4)
    pressure_cq_lower: '0.6 -0.5 -0.5'  # [1] chamber A's pressure loop: projection lower bounds of a0 a1 a2
    pressure_cq_upper: '1.4 0.5 0.5'  # [1] chamber A's pressure loop: projection upper bounds of a0 a1 a2
    pressure_rls_initial_gain: 10.0  # [1] chamber A's pressure loop: Gamma_2(0) = this * I (regression scaled by 1e6 Pa/s)
    pressure_rls_forgetting_per_s: 0.2  # [1/s] chamber A's pressure loop: forgetting factor alpha_2, Eq. (22)
    pressure_rls_normalisation: 1.0  # [1] chamber A's pressure loop: nu of Eq. (21)-(22)
    pressure_rls_gain_limit: 100.0  # [1] chamber A's pressure loop: no forgetting while trace(Gamma_2) exceeds this
    pressure_rls_filter_time_constant_s: 0.02  # [s] chamber A's pressure loop: tau of the regression filter 1/(tau s + 1)
    valve_hysteresis_v: 0.0416  # [V] width of the spool's play, measured by identify-valve: the command is its inverse (0: sent unchanged, a static valve)
    valve_play_reversal_v: 0.2  # [V] the inverse of the play changes side once the voltage wanted has reversed by more than this, plus the noise part (0 and no noise part: at every reversal)
    valve_play_decision_time_constant_s: 0.0076762  # [s] the inverse of the play decides a reversal on the voltage wanted low-passed with this time constant (0: on the voltage itself)
    valve_play_reversal_noise_ratio: 0.1  # [1] the reversal grows by this times the mean change of the voltage wanted from one period to the next (its noise; 0: a fixed reversal)
    valve_play_noise_time_constant_s: 0.1  # [s] the mean change of the voltage wanted (the reversal's noise part) is taken over about this time
kalman_node:
  ros__parameters:
    chamber_a_process_noise_pa_per_s2: 60137300.0  # [Pa/s^2] chamber A's filter: std of its white second derivative (with chamber_a_model_input, of the model's rate error)
    chamber_a_model_input: false  # [] chamber A's filter predicts with the model's rate for valve A's applied voltage, as chamber B's with model_input
    position_noise_m: 5e-06  # [m] the carriage's filter: std of the position sensor's noise
    velocity_noise_m_per_s: 0.001  # [m/s] the carriage's filter: std of the reported velocity's noise
    jerk_noise_m_per_s3: 78.277  # [m/s^3] the carriage's filter: std of its white jerk (how fast it lets the acceleration change)

# Internal state of the motion ARC of valve A after each of POINTS steps (docs/equations.md, "Closed-loop motion").
# Only a recorder or a plot reads it, so it travels POINTS steps to a message (see RigTruth).
# Point i is the step stamped header.stamp + i * period_ns; the first `count` points are valid.
# Sent when POINTS are in, before a gap in the steps and at the session's last step.
std_msgs/Header header         # stamp: the first point's step (the sample it answered)
uint32 period_ns               # time between points [ns]
uint32 count                   # valid points, 1..POINTS
float64[10] x_error_m          # e = x - x_d (estimated position, the reference clamped to the software end positions) [m]
float64[10] force_desired_n    # F_d, the force the carriage needs [N]
float64[10] p_a_desired_pa     # p_ad = p_b + F_d / A [Pa]
float64[10] dp_a_desired_pa_per_s # its calculable rate [Pa/s]
float64[10] sliding_m_per_s    # s = e' + k1 e [m/s]
float64[10] mass_hat_kg        # estimate of the moving mass [kg]
float64[10] viscous_hat_ns_per_m # estimate of the viscous friction [N s/m]
float64[10] coulomb_hat_n      # estimate of the Coulomb friction [N]
float64[10] static_hat_n       # estimate of the static friction's excess [N]
float64[10] load_hat_n         # estimate of the load, a lumped disturbance force [N]
float64[10] p_a_error_pa       # chamber A: p_a - p_ad [Pa]
float64[10] q_md_a_kg_per_s    # chamber A: desired virtual mass flow, Eq. (8) [kg/s]
float64[10] d_p0_hat_a_pa_per_s # chamber A: lumped disturbance estimate, Eq. (16) [Pa/s]
float64[30] cq_a_charging      # chamber A: [a0, a1, a2] of C_q on the charging path: point i at 3i..3i+2
float64[30] cq_a_discharging   # chamber A: the same on the discharging path
float64[10] voltage_v          # command sent [V]
bool[10] saturated             # p_ad held at what chamber A can reach, or the flow outside what 0..10 V can give
bool[10] motion_complete       # within complete_band_m of the reference at rest for complete_time_s
bool[10] reference_clamped     # the reference passed a software end position and was held at it

uint32 POINTS=10

# Internal state of the adaptive robust pressure controller after each of POINTS steps (seed Eq. 8-22).
# Only a recorder or a plot reads it, so it travels POINTS steps to a message (see RigTruth).
# Point i is the step stamped header.stamp + i * period_ns; the first `count` points are valid.
# Sent when POINTS are in, before a gap in the steps and at the session's last step.
std_msgs/Header header         # stamp: the first point's step (the sample it answered)
uint32 period_ns               # time between points [ns]
uint32 count                   # valid points, 1..POINTS
float64[10] error_pa           # e_p = p_b - p_bd [Pa]
float64[10] q_md_kg_per_s      # desired virtual mass flow q_md, Eq. (8) [kg/s]
float64[10] q_mda_kg_per_s     # model compensation, Eq. (9) [kg/s]
float64[10] q_mds1_kg_per_s    # linear robust feedback, Eq. (11) [kg/s]
float64[10] q_mds2_kg_per_s    # nonlinear robust feedback, Eq. (12) [kg/s]
float64[10] d_p0_hat_pa_per_s  # lumped disturbance estimate, Eq. (16) [Pa/s]
float64[30] cq_charging        # [a0, a1, a2] of C_q on the charging path, Eq. (4): point i at 3i..3i+2
float64[30] cq_discharging     # [a0, a1, a2] of C_q on the discharging path, Eq. (4): point i at 3i..3i+2
float64[10] effective_area_m2  # A_e(u) of the path that carries the net flow [m^2]
float64[10] voltage_v          # command sent [V]
bool[10] saturated             # the desired flow lay outside what 0..10 V can give

uint32 POINTS=10

# Internal state of the adaptive robust pressure controller after one step (seed Eq. 8-22).
std_msgs/Header header
float64 error_pa               # e_p = p_b - p_bd [Pa]
float64 q_md_kg_per_s          # desired virtual mass flow q_md, Eq. (8) [kg/s]
float64 q_mda_kg_per_s         # model compensation, Eq. (9) [kg/s]
float64 q_mds1_kg_per_s        # linear robust feedback, Eq. (11) [kg/s]
float64 q_mds2_kg_per_s        # nonlinear robust feedback, Eq. (12) [kg/s]
float64 d_p0_hat_pa_per_s      # lumped disturbance estimate, Eq. (16) [Pa/s]
float64[3] cq_charging         # [a0, a1, a2] of C_q on the charging path, Eq. (4)
float64[3] cq_discharging      # [a0, a1, a2] of C_q on the discharging path, Eq. (4)
float64 effective_area_m2      # A_e(u) of the path that carries the net flow [m^2]
float64 voltage_v              # command sent [V]
bool saturated                 # the desired flow lay outside what 0..10 V can give

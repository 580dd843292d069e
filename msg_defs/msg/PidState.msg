# Internal state of the PID comparator after one step.
std_msgs/Header header
float64 error_pa               # p_bd - p_b as the PID sees it [Pa]
float64 p_term_v               # proportional contribution [V]
float64 i_term_v               # integral contribution [V]
float64 d_term_v               # filtered derivative contribution [V]
float64 voltage_v              # command sent [V]
bool saturated                 # output clamp active

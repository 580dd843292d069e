# Internal state of the PID comparator after each of POINTS steps.
# Only a recorder or a plot reads it, so it travels POINTS steps to a message (see RigTruth).
# Point i is the step stamped header.stamp + i * period_ns; the first `count` points are valid.
# Sent when POINTS are in, before a gap in the steps and at the session's last step.
std_msgs/Header header         # stamp: the first point's step (the sample it answered)
uint32 period_ns               # time between points [ns]
uint32 count                   # valid points, 1..POINTS
float64[10] error_pa           # p_bd - p_b as the PID sees it [Pa]
float64[10] p_term_v           # proportional contribution [V]
float64[10] i_term_v           # integral contribution [V]
float64[10] d_term_v           # filtered derivative contribution [V]
float64[10] voltage_v          # command sent [V]
bool[10] saturated             # output clamp active

uint32 POINTS=10

# Internal state of the motion state controller of valve A after each of POINTS steps.
# Only a recorder or a plot reads it, so it travels POINTS steps to a message (see RigTruth).
# Point i is the step stamped header.stamp + i * period_ns; the first `count` points are valid.
# Sent when POINTS are in, before a gap in the steps and at the session's last step.
std_msgs/Header header         # stamp: the first point's step (the sample it answered)
uint32 period_ns               # time between points [ns]
uint32 count                   # valid points, 1..POINTS
float64[10] x_error_m          # e = x - x_d (estimated position, the reference clamped to the software end positions) [m]
float64[10] p_term_v           # position feedback [V]
float64[10] i_term_v           # integral [V]
float64[10] d_term_v           # velocity feedback [V]
float64[10] a_term_v           # acceleration feedback [V]
float64[10] feedforward_v      # velocity, acceleration and friction feed-forward [V]
float64[10] voltage_v          # command sent [V]
bool[10] saturated             # output clamp active
bool[10] motion_complete       # within complete_band_m of the reference at rest for complete_time_s
bool[10] reference_clamped     # the reference passed a software end position and was held at it

uint32 POINTS=10

# The desired chamber B pressure ahead of time: a preview, as trajectory_msgs hands a trajectory
# to a controller. Point i holds for the sample at header.stamp + i * sample_period. A newer
# preview replaces an older one from its first point on, so the reference can change live.
std_msgs/Header header                    # stamp: the sample instant of point 0
builtin_interfaces/Duration sample_period # spacing of the points (the control period)
float64[] pressure_pa                     # desired absolute pressure p_bd [Pa]
float64[] rate_pa_per_s                   # its time derivative dp_bd/dt [Pa/s]
float64[] position_m                      # desired carriage position of the open-loop motion [m], NaN if none

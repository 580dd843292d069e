# The references ahead of time, chamber B's pressure and the carriage's motion: a preview, as
# trajectory_msgs hands a trajectory to a controller. Point i holds for the sample at header.stamp + i * sample_period. A newer
# preview replaces an older one from its first point on, so the reference can change live.
std_msgs/Header header                    # stamp: the sample instant of point 0
builtin_interfaces/Duration sample_period # spacing of the points (the control period)
float64[] pressure_pa                     # desired absolute pressure p_bd [Pa]
float64[] rate_pa_per_s                   # its time derivative dp_bd/dt [Pa/s]
float64[] position_m                      # desired carriage position [m], NaN if none
float64[] velocity_m_per_s                # its velocity [m/s], NaN if none
float64[] acceleration_m_per_s2           # its acceleration [m/s^2], NaN if none
float64[] jerk_m_per_s3                   # its jerk [m/s^3], NaN if none

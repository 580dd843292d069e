# Desired chamber B pressure trajectory sample.
std_msgs/Header header
float64 pressure_pa            # desired absolute pressure p_bd [Pa]
float64 rate_pa_per_s          # its time derivative dp_bd/dt [Pa/s]

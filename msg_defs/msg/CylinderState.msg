# Measured state of the rodless cylinder's carriage.
# x = 0 at the chamber A end stop; positive toward chamber B (compresses chamber B).
std_msgs/Header header
float64 position_m          # carriage position [m]
float64 velocity_m_per_s    # carriage velocity as the rig reports it [m/s]

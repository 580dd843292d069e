# The Kalman filters' estimates of one sample instant: chamber B, the supply, chamber A and the
# carriage, and the sample's other readings passed on as measured, so that the nodes downstream
# (the controllers of both valves) answer this one message a period instead of joining it with rig/sample.
std_msgs/Header header         # stamp: the rig/sample it answers
ChannelEstimate chamber_b
ChannelEstimate supply
uint32 rejected                # readings of this sample rejected as implausible (bit 0 chamber B, bit 1 supply)
float64 measured_pressure_a_pa # chamber A, absolute [Pa], as the sample has it (not filtered)
float64 measured_pressure_b_pa # chamber B, absolute [Pa], as the sample has it (chamber_b is its estimate)
float64 position_m             # carriage position [m], as the sample has it
float64 velocity_m_per_s       # carriage velocity [m/s], as the sample has it
ChannelEstimate chamber_a       # chamber A's pressure and rate (its own filter)
float64 position_estimate_m    # the carriage's filter: position [m]
float64 velocity_estimate_m_per_s      # velocity [m/s]
float64 acceleration_estimate_m_per_s2 # acceleration [m/s^2]

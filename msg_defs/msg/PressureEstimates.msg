# The Kalman filter's estimates of one sample instant: chamber B and the supply, and the sample's
# other readings passed on as measured, so that the nodes downstream (trajectory, controller)
# answer this one message a period instead of joining it with rig/sample.
std_msgs/Header header         # stamp: the rig/sample it answers
ChannelEstimate chamber_b
ChannelEstimate supply
uint32 rejected                # readings of this sample rejected as implausible (bit 0 chamber B, bit 1 supply)
float64 measured_pressure_a_pa # chamber A, absolute [Pa], as the sample has it (not filtered)
float64 measured_pressure_b_pa # chamber B, absolute [Pa], as the sample has it (chamber_b is its estimate)
float64 position_m             # carriage position [m], as the sample has it
float64 velocity_m_per_s       # carriage velocity [m/s], as the sample has it

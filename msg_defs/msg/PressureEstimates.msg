# The Kalman filter's estimates of one sample instant: chamber B and the supply.
std_msgs/Header header         # stamp: the rig/sample it answers
ChannelEstimate chamber_b
ChannelEstimate supply
uint32 rejected                # readings of this sample rejected as implausible (bit 0 chamber B, bit 1 supply)

# What a simulated rig really did at its sample instants (sim backend only; a real rig has no truth).
# Only a recorder or a plot reads it, so it travels POINTS samples to a message rather than one:
# a message costs every process it reaches about the same whatever its size (docs/graph.md).
# Point i is the sample instant header.stamp + i * period_ns; the first `count` points are valid.
# Sent when POINTS are in, before a gap in the samples (an overrun) and at the end of a session.
std_msgs/Header header         # stamp: the first point's sample instant, as on rig/sample
uint32 period_ns               # time between points [ns]
uint32 count                   # valid points, 1..POINTS
float64[10] pressure_a_pa      # chamber A, absolute [Pa]
float64[10] pressure_b_pa      # chamber B, absolute [Pa]
float64[10] supply_pressure_pa # supply, absolute [Pa]
float64[10] position_m         # carriage position [m]
float64[10] velocity_m_per_s   # carriage velocity [m/s]
float64[10] temperature_b_k    # chamber B gas temperature [K]

uint32 POINTS=10

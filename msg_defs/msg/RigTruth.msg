# What a simulated rig really did at a sample instant (sim backend only; a real rig has no truth).
std_msgs/Header header         # stamp: the same sample instant as rig/sample
float64 pressure_a_pa          # chamber A, absolute [Pa]
float64 pressure_b_pa          # chamber B, absolute [Pa]
float64 supply_pressure_pa     # supply, absolute [Pa]
float64 position_m             # carriage position [m]
float64 velocity_m_per_s       # carriage velocity [m/s]
float64 temperature_b_k        # chamber B gas temperature [K]

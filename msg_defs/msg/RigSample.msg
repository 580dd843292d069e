# One sample instant of the rig: every sensor the control loop reads, taken together.
# Published by plant_node (the bridge) once per control period; the estimator, the trajectory
# generator and the controller all answer it by its stamp.
std_msgs/Header header         # stamp: the sample instant (the rig's clock; sim time in lockstep)
float64 pressure_a_pa          # chamber A, absolute [Pa]
float64 pressure_b_pa          # chamber B, absolute [Pa]
float64 supply_pressure_pa     # supply, absolute [Pa]
float64 pressure_variance_pa2  # variance of each pressure reading [Pa^2]
float64 position_m             # carriage position, 0 at the chamber A end stop, + toward B [m]
float64 velocity_m_per_s       # carriage velocity as the rig reports it [m/s]
uint32 status                  # bit flags, STATUS_* below, of the bridge and the rig at this sample
float64 valve_a_applied_v      # valve A voltage the rig applied over the period that ended at this sample [V]; NaN: none yet or not reported
float64 valve_b_applied_v      # the same for valve B (the safe state's voltage when it held the safe state) [V]

uint32 STATUS_SAFE_STATE=1     # commands were stale: both valves held in the safe state this period
uint32 STATUS_INTERLOCK=2      # the over-pressure interlock limited valve B (no charging)
uint32 STATUS_VENTING=4        # chamber B above max_pressure_b_pa: valve B venting
uint32 STATUS_SENSOR_FAULT=8   # the rig flagged a sensor reading as invalid
uint32 STATUS_OVERRUN=16       # the period before this sample ran late (real time)

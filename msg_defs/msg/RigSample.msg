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
uint32 STATUS_INTERLOCK=2      # the over-pressure interlock limited valve B (no charging of chamber B)
uint32 STATUS_VENTING=4        # chamber B above max_pressure_b_pa: valve B venting (or the rig vented a chamber)
uint32 STATUS_SENSOR_FAULT=8   # the rig flagged a sensor reading as invalid
uint32 STATUS_OVERRUN=16       # the period before this sample ran late (real time)
uint32 STATUS_WATCHDOG=32      # the safe state of the period before this sample was the rig's watchdog's
uint32 STATUS_INTERLOCK_A=64   # the over-pressure interlock limited valve A (no charging of chamber A)
uint32 STATUS_VENTING_A=128    # chamber A above max_pressure_a_pa: valve A venting
uint32 STATUS_END_POSITION=256 # the carriage past a software end position: commands driving it further out held at the closed centre

# Command to one proportional valve (MPYE class: 0..10 V, 5 V closed centre).
std_msgs/Header header
float64 voltage_v              # commanded voltage, already clamped to 0..10 V [V]
bool saturated                 # true when the controller asked for more than 0..10 V allows

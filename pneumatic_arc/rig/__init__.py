"""The rig link: what the bridge node needs from a rig, the UDP protocol to an I/O target, and
the simulator behind that protocol (the reference target). ROS-free."""

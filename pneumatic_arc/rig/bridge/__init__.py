"""The bridge's side of the rig link, ROS-free: what a backend does (I/O only), the backends shipped
(``sim``, ``udp``) and how others plug in, and the bridge's session logic (:class:`Bridge`: command
pairs, the guards, the counts, the safe state and the end of a session) that ``plant_node`` wraps."""

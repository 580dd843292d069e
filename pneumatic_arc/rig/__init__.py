"""The rig link, ROS-free, a room for each side:

- :mod:`pneumatic_arc.rig.link`: the protocol's datagrams, addresses and shared limits;
- :mod:`pneumatic_arc.rig.bridge`: the bridge's side (backends, the bridge's session logic);
- :mod:`pneumatic_arc.rig.target`: the reference target (rules, socket and clock, simulator);
- :mod:`pneumatic_arc.rig.check`: ``rig-check``, the bridge's side played against any target to
  grade it rule by rule.
"""

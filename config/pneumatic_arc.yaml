arc_node:
  ros__parameters: {}

# belief_node parameters (docs/belief.md).  Run:
#   belief_node --ros-args --params-file config/belief_node.yaml
# Floating-point values must be written with a decimal point (ROS parameters are typed).
belief_node:
  ros__parameters:
    rooms: [R1, R4, R8]     # candidate rooms, order of the published vectors
    p_detect: 0.95          # P(seen | human in the room looked into)
    p_false_alarm: 0.02     # P(seen | human elsewhere); must be < p_detect
    forgetting: 0.9         # habit forgetting factor lambda per round, (0, 1]
    pseudo_count: 0.1       # habit pseudo-count alpha per room, > 0
    publish_rate: 1.0       # Hz, periodic republishing (0 = on change only)

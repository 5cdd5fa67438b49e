# switcher_node parameters (docs/ros.md).  Run:
#   ros2 run rsr_ros switcher_node --ros-args --params-file config/switcher_node.yaml
# Floating-point values must be written with a decimal point (ROS parameters are typed).
switcher_node:
  ros__parameters:
    bundle: ""               # strategy bundle; "" = share/rsr_ros/strategies/service_robot/bundle.json
    config: ""               # domain config (floor plan, battery); "" = packaged service_robot.yaml
    belief_timeout: 10.0     # s; an older belief counts as absent (0 = never); belief_node republishes at 1 Hz
    arrival_tolerance: 0.25  # m; the robot is at a waypoint within this (> the navigator's 0.10 m)
    frame_id: map            # frame of the floor plan; goals are stamped with it, odom must use it

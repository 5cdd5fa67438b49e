# Parameters of rsr_ros sim_node (ros2 run rsr_ros sim_node --ros-args --params-file config/sim_node.yaml).
# The floor plan, robot, battery and human spots come from `config` (service_robot.yaml;
# empty = the packaged one).  Units: seconds, metres, probabilities in [0, 1].
sim_node:
  ros__parameters:
    seed: 0
    config: ""                      # path of service_robot.yaml; "" = packaged config
    real_time_factor: 0.0           # simulated s per wall s; 0 = as fast as possible
    publish_rate: 20.0              # Hz of simulated time for odom, amcl_pose and battery_state
    time_step: 0.02                 # s simulated per physics step
    missed_detection: 0.05          # P(not seen | human in view)
    false_alarm: 0.02               # P(seen | human not in view)
    sensing_range: 4.0              # m
    navigation_mode: planner        # planner (free space, Nav2-like) | waypoints (graph)
    fail_abort: 0.0                 # P(injected navigation abort) per goal (planner mode)
    fail_detour: 0.0                # P(injected detour) per goal
    fail_stall: 0.0                 # P(injected stall) per goal
    stall_duration: 5.0             # s an injected stall lasts
    scan_rate: 0.0                  # Hz (sim time) of /scan; 0 = no laser (the loop: speed)
    cmd_vel_timeout: 0.5            # s (sim time) one cmd_vel message drives the robot
    # REP 105 says `odom`; the sim's odom frame coincides with map (identity map -> odom), so
    # a map-frame Odometry consumer (switcher_node with pose_source map) reads odom as is.
    odom_frame: map
    # The human's true distribution over the candidate rooms [R1, R4, R8], per round:
    # YAML list of {from_round, p}; the last entry with from_round <= round applies.
    schedule: "[{from_round: 0, p: [0.7, 0.1, 0.2]}, {from_round: 10, p: [0.1, 0.7, 0.2]}, {from_round: 20, p: [0.2, 0.1, 0.7]}]"

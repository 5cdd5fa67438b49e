# switcher_node parameters (docs/ros.md).  Run:
#   ros2 run rsr_ros switcher_node --ros-args --params-file config/switcher_node.yaml
# Floating-point values must be written with a decimal point (ROS parameters are typed).
switcher_node:
  ros__parameters:
    bundle: ""               # strategy bundle; "" = share/rsr_ros/strategies/service_robot/bundle.json
    config: ""               # domain config (floor plan, battery); "" = packaged service_robot.yaml
    belief_timeout: 10.0     # s; an older belief counts as absent (0 = never); belief_node republishes at 1 Hz
    arrival_tolerance: 0.35  # m; arrived at the goal (decision point) within this: Nav2's xy_goal_tolerance 0.25 + 0.10
    frame_id: map            # frame of the floor plan; goals are stamped with it, poses must be in it
    pose_source: amcl        # amcl: amcl_pose (map); odom: Odometry on odom in odom_frame + map_to_odom; map: Odometry on odom in map
    odom_frame: odom         # frame of odom poses with pose_source odom (REP 105)
    map_to_odom: [0.0, 0.0, 0.0]  # [x m, y m, yaw rad]: fixed pose of odom_frame in frame_id (pose_source odom)
    goal_period: 5.0         # wall s between re-sends of the current goal (0 = on change, new subscriber, abort, overdue only)
    goal_output: topic       # topic: PoseStamped on goal_pose; action: Nav2 NavigateToPose on navigate_to_pose (needs nav2_msgs)
    action_server_timeout: 5.0  # wall s activate waits for the NavigateToPose server (goal_output action)
    library: false           # the runtime strategy library (docs/ros.md "The strategy library"); off on a robot
    library_mode: free       # free: adopted when ready; deterministic: at the first legal switch after the request (needs lock_step)
    library_gap_threshold: 0.02  # request rho_p where the certified relative gap at p exceeds this
    library_cap: 10          # strategies held at most (offline included); the least recently active learned one is evicted
    library_time_limit: 120.0  # s per synthesis before the worker is killed (the robot plays on, WARN diagnostic)
    behavior_tree: ""        # NavigateToPose goal's behavior_tree (goal_output action); "" = bt_navigator's default
    # every endpoint's QoS can be overridden, e.g. a reliable battery subscription:
    # qos_overrides./battery_state.subscription.reliability: reliable

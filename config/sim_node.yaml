# Parameters of rsr_ros sim_node (ros2 run rsr_ros sim_node --ros-args --params-file config/sim_node.yaml).
# The floor plan, robot, battery and human spots come from `config` (service_robot.yaml;
# empty = the packaged one).  Units: seconds, metres, probabilities in [0, 1].
sim_node:
  ros__parameters:
    seed: 0
    config: ""                      # path of service_robot.yaml; "" = packaged config
    real_time_factor: 0.0           # simulated s per wall s; 0 = as fast as possible
    publish_rate: 20.0              # Hz of simulated time for /odom and /battery
    time_step: 0.02                 # s simulated per physics step
    missed_detection: 0.05          # P(not seen | human in view)
    false_alarm: 0.02               # P(seen | human not in view)
    sensing_range: 4.0              # m
    # The human's true distribution over the candidate rooms [R1, R4, R8], per round:
    # YAML list of {from_round, p}; the last entry with from_round <= round applies.
    schedule: "[{from_round: 0, p: [0.7, 0.1, 0.2]}, {from_round: 10, p: [0.1, 0.7, 0.2]}, {from_round: 20, p: [0.2, 0.1, 0.7]}]"

# Recorder node (rsr_ros/nodes/recorder_node.py): every loop topic -> one rosbag2-compatible MCAP.
#   recorder_node --ros-args --params-file config/recorder_node.yaml [-p output:=runs/x.mcap]
recorder:
  ros__parameters:
    output: ''                     # '' = a new rosbag2_<date>-<time>/ bag in the working folder;
                                   # or a new .mcap path / bag directory (an existing log is refused)
    # topics: not set = every topic of the loop (rsr_ros.runtime.wire.RECORDED_TOPICS);
    #   a list of absolute names records only those, e.g. topics: [/decision, /belief]
    chunk_size: 786432             # bytes of uncompressed records per chunk (rosbag2's default)
    compression: zstd              # zstd | lz4 | none
    flush_period: 1.0              # s between chunk flushes: the most a SIGKILL can lose
    discovery_period: 0.2          # s between graph polls for newly published topics

# Default parameters of the `recorder` node (ros2 run auv_planner_ros recorder --ros-args
# --params-file config/recorder.yaml -p output:=/path/to/new_bag). See msg_docs/recorder.md.
recorder:
  ros__parameters:
    output: ""                # bag directory to create; required, must not exist
    # topics to record; [""] (or an empty list) records every topic discovered
    topics: ["map", "currents", "goal_pose", "odom", "plan", "cmd_vel", "diagnostics"]
    storage: "mcap"           # only mcap
    compression: "none"       # MCAP chunk compression: none, zstd, lz4
    max_bag_size: 0           # size on disk per file (compressed, indexes included); 0 = never
    max_bag_duration: 0.0     # seconds per file before a split; 0 = never
    queue_depth: 1000         # subscription history depth (no drops under bursts)
    discovery_period: 0.5     # seconds between topic discovery polls
    flush_interval: 0.5       # seconds between forced flushes (bounds loss on kill -9)

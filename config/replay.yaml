# Default parameters of the `replay` node (ros2 run auv_planner_ros replay --ros-args
# --params-file config/replay.yaml -p bag:=/path/to/bag). See msg_docs/replay.md.
replay:
  ros__parameters:
    bag: ""                   # bag directory or .mcap file; required
    rate: 1.0                 # playback speed factor
    loop: false               # start over at the end
    start_offset: 0.0         # seconds into the bag to start from
    topics: [""]              # topics to play; [""] plays every topic
    remap: [""]               # renames, each "from:=to" (quote them), e.g. ["/map:=/map_old"]
    delay: 1.0                # seconds before the first message (discovery)
    wait_for_subscribers: 0.0 # then wait up to this long for a subscriber on every topic
    ack_timeout: 5.0          # at the end, wait this long for reliable acknowledgements
    skip_damaged_chunks: false  # play a damaged bag without its damaged chunks (else refuse)
    qos_profile_overrides_path: ""  # rosbag2 QoS override file (ros2 bag play's format)

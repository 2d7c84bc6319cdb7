rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  duration:
    nanoseconds: 26968000000
  starting_time:
    nanoseconds_since_epoch: 2000000
  message_count: 24273
  topics_with_message_count:
    - topic_metadata:
        name: /needle/joint_states
        type: sensor_msgs/msg/JointState
        serialization_format: cdr
        offered_qos_profiles: "- history: keep_last\n  depth: 100\n  reliability: reliable\n  durability: volatile\n  deadline:\n    sec: 9223372036\n    nsec: 854775807\n  lifespan:\n    sec: 9223372036\n    nsec: 854775807\n  liveliness: automatic\n  liveliness_lease_duration:\n    sec: 9223372036\n    nsec: 854775807\n  avoid_ros_namespace_conventions: false"
        type_description_hash: RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
      message_count: 13485
    - topic_metadata:
        name: /needle/wrench
        type: geometry_msgs/msg/WrenchStamped
        serialization_format: cdr
        offered_qos_profiles: "- history: keep_last\n  depth: 100\n  reliability: reliable\n  durability: volatile\n  deadline:\n    sec: 9223372036\n    nsec: 854775807\n  lifespan:\n    sec: 9223372036\n    nsec: 854775807\n  liveliness: automatic\n  liveliness_lease_duration:\n    sec: 9223372036\n    nsec: 854775807\n  avoid_ros_namespace_conventions: false"
        type_description_hash: RIHS01_8dc3deaf06b2ab281f9f9a742a8961c328ca7cec16e3fd6586d3a5c83fa78f77
      message_count: 2697
    - topic_metadata:
        name: /needle/sim/truth
        type: needle_msgs/msg/InsertionTruth
        serialization_format: cdr
        offered_qos_profiles: "- history: keep_last\n  depth: 100\n  reliability: reliable\n  durability: volatile\n  deadline:\n    sec: 9223372036\n    nsec: 854775807\n  lifespan:\n    sec: 9223372036\n    nsec: 854775807\n  liveliness: automatic\n  liveliness_lease_duration:\n    sec: 9223372036\n    nsec: 854775807\n  avoid_ros_namespace_conventions: false"
        type_description_hash: RIHS01_11170558b05548ca400b462c5703ac8e9f1559f2bbc4e369e1a63c4edac4e0b5
      message_count: 2697
    - topic_metadata:
        name: /needle/tip_pose
        type: geometry_msgs/msg/PoseStamped
        serialization_format: cdr
        offered_qos_profiles: "- history: keep_last\n  depth: 10\n  reliability: reliable\n  durability: volatile\n  deadline:\n    sec: 9223372036\n    nsec: 854775807\n  lifespan:\n    sec: 9223372036\n    nsec: 854775807\n  liveliness: automatic\n  liveliness_lease_duration:\n    sec: 9223372036\n    nsec: 854775807\n  avoid_ros_namespace_conventions: false"
        type_description_hash: RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8
      message_count: 2697
    - topic_metadata:
        name: /clock
        type: rosgraph_msgs/msg/Clock
        serialization_format: cdr
        offered_qos_profiles: "- history: keep_last\n  depth: 10\n  reliability: reliable\n  durability: volatile\n  deadline:\n    sec: 9223372036\n    nsec: 854775807\n  lifespan:\n    sec: 9223372036\n    nsec: 854775807\n  liveliness: automatic\n  liveliness_lease_duration:\n    sec: 9223372036\n    nsec: 854775807\n  avoid_ros_namespace_conventions: false"
        type_description_hash: RIHS01_692f7a66e93a3c83e71765d033b60349ba68023a8c689a79e48078bcb5c58564
      message_count: 2697
  compression_format: ""
  compression_mode: ""
  relative_file_paths:
    - insert_dragged_500hz_0.mcap
  files:
    - path: insert_dragged_500hz_0.mcap
      starting_time:
        nanoseconds_since_epoch: 2000000
      duration:
        nanoseconds: 26968000000
      message_count: 24273
  custom_data:
    generator: "tools/make_reference_bags.py"
    scenario: "insert-hold-retract as insert_12mm_s_500hz on another robot and tissue, none of it tuned on: joint states at 500 Hz, wrench at 100 Hz, a 1 um encoder, a 30 g needle, the liver dragged between the grid points of the tissue bank (k 200 N/m, c 80 N s/m)"
    preset: "porcine_liver"
    seed: "18"
    overrides: "profile=insert_hold_retract, profile.speed=0.0127, profile.depth=0.09, profile.hold_time=10.0, profile.retract=True, wrench_decimation=10, encoder.resolution=[7.853981633974482e-06, 7.853981633974482e-06, 1e-06, 3.9269908169872414e-05, 1e-06], needle.mass=0.03, tissue.stiffness=200.0, tissue.damping=80.0"
    joint_decimation: "2"
    time_source: "simulated time from 0 (as robot_sim with use_sim_time:=true)"
  ros_distro: jazzy

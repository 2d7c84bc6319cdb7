rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  duration:
    nanoseconds: 61999000000
  starting_time:
    nanoseconds_since_epoch: 1000000
  message_count: 111600
  topics_with_message_count:
    - topic_metadata:
        name: /needle/joint_states
        type: sensor_msgs/msg/JointState
        serialization_format: cdr
        offered_qos_profiles: "- history: keep_last\n  depth: 100\n  reliability: reliable\n  durability: volatile\n  deadline:\n    sec: 9223372036\n    nsec: 854775807\n  lifespan:\n    sec: 9223372036\n    nsec: 854775807\n  liveliness: automatic\n  liveliness_lease_duration:\n    sec: 9223372036\n    nsec: 854775807\n  avoid_ros_namespace_conventions: false"
        type_description_hash: RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
      message_count: 62000
    - topic_metadata:
        name: /needle/wrench
        type: geometry_msgs/msg/WrenchStamped
        serialization_format: cdr
        offered_qos_profiles: "- history: keep_last\n  depth: 100\n  reliability: reliable\n  durability: volatile\n  deadline:\n    sec: 9223372036\n    nsec: 854775807\n  lifespan:\n    sec: 9223372036\n    nsec: 854775807\n  liveliness: automatic\n  liveliness_lease_duration:\n    sec: 9223372036\n    nsec: 854775807\n  avoid_ros_namespace_conventions: false"
        type_description_hash: RIHS01_8dc3deaf06b2ab281f9f9a742a8961c328ca7cec16e3fd6586d3a5c83fa78f77
      message_count: 12400
    - topic_metadata:
        name: /needle/sim/truth
        type: needle_msgs/msg/InsertionTruth
        serialization_format: cdr
        offered_qos_profiles: "- history: keep_last\n  depth: 100\n  reliability: reliable\n  durability: volatile\n  deadline:\n    sec: 9223372036\n    nsec: 854775807\n  lifespan:\n    sec: 9223372036\n    nsec: 854775807\n  liveliness: automatic\n  liveliness_lease_duration:\n    sec: 9223372036\n    nsec: 854775807\n  avoid_ros_namespace_conventions: false"
        type_description_hash: RIHS01_123cba0d3d39d38dfb18129d4ff4d9f6d674a47e809398aa0206298961e3242a
      message_count: 12400
    - topic_metadata:
        name: /needle/tip_pose
        type: geometry_msgs/msg/PoseStamped
        serialization_format: cdr
        offered_qos_profiles: "- history: keep_last\n  depth: 10\n  reliability: reliable\n  durability: volatile\n  deadline:\n    sec: 9223372036\n    nsec: 854775807\n  lifespan:\n    sec: 9223372036\n    nsec: 854775807\n  liveliness: automatic\n  liveliness_lease_duration:\n    sec: 9223372036\n    nsec: 854775807\n  avoid_ros_namespace_conventions: false"
        type_description_hash: RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8
      message_count: 12400
    - topic_metadata:
        name: /clock
        type: rosgraph_msgs/msg/Clock
        serialization_format: cdr
        offered_qos_profiles: "- history: keep_last\n  depth: 10\n  reliability: reliable\n  durability: volatile\n  deadline:\n    sec: 9223372036\n    nsec: 854775807\n  lifespan:\n    sec: 9223372036\n    nsec: 854775807\n  liveliness: automatic\n  liveliness_lease_duration:\n    sec: 9223372036\n    nsec: 854775807\n  avoid_ros_namespace_conventions: false"
        type_description_hash: RIHS01_692f7a66e93a3c83e71765d033b60349ba68023a8c689a79e48078bcb5c58564
      message_count: 12400
  compression_format: ""
  compression_mode: ""
  relative_file_paths:
    - calibration_porcine_spin_0.mcap
  files:
    - path: calibration_porcine_spin_0.mcap
      starting_time:
        nanoseconds_since_epoch: 1000000
      duration:
        nanoseconds: 61999000000
      message_count: 111600
  custom_data:
    generator: "tools/make_reference_bags.py"
    scenario: "calibration strokes as calibration_porcine_tissue with the needle spinning (000: oscillatory rotation, 1 Hz, 60 rpm peak); the 18 GA needle (r = 0.635 mm)"
    preset: "porcine_tissue"
    seed: "19"
    overrides: "profile=waypoints, profile.interpolation=pchip, profile.file=tools/profiles/calibration_porcine_tissue.yaml, profile.spin=oscillating, profile.spin_rate=6.283185307179586, profile.spin_frequency=1.0"
    time_source: "simulated time from 0 (as robot_sim with use_sim_time:=true)"
  ros_distro: jazzy

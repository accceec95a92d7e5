rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data:
    description: "Like paper Fig. 5, sideways: a 6 s sequence of impulsive and constant
      pushes of changing size and height (pelvis 0.661 m, torso 1.0 m, head), to the
      left and to the right, each followed by 0.6-1 s before the next, then 2.5 s
      to recover. Heights stay on the lateral tables' rows (0.661 m to the head) and
      sizes within what the node-suite chain recovers with them (the chain, estimator
      in the loop, is weaker than the tables alone: README, Results)."
    duration: '8.1'
    generator: balance-make-bags from push_scenarios_lateral.yaml
    pushes: '[{kind: impulse, size: 4.0, height: 1.314, direction: -1.570796, start:
      0.5, duration: 0.1}, {kind: constant, size: 10.0, height: 1.0, direction: 1.570796,
      start: 1.3, duration: 1.0}, {kind: impulse, size: 3.0, height: 0.661, direction:
      1.570796, start: 3.0, duration: 0.1}, {kind: constant, size: 10.0, height: 1.314,
      direction: -1.570796, start: 3.8, duration: 1.0}, {kind: impulse, size: 4.0,
      height: 1.0, direction: -1.570796, start: 5.5, duration: 0.1}]'
    recovery: '2.5'
    scenario: lateral_mixed_sequence
    stamps: seconds from the scenario start (push_player shifts them to sim 
      time)
  duration:
    nanoseconds: 7600000000
  files:
  - duration:
      nanoseconds: 7600000000
    message_count: 11
    path: lateral_mixed_sequence_0.mcap
    starting_time:
      nanoseconds_since_epoch: 500000000
  message_count: 11
  relative_file_paths:
  - lateral_mixed_sequence_0.mcap
  ros_distro: jazzy
  starting_time:
    nanoseconds_since_epoch: 500000000
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 11
    topic_metadata:
      name: /push/request
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 1000
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: reliable
      serialization_format: cdr
      type: geometry_msgs/msg/WrenchStamped
      type_description_hash: 
        RIHS01_8dc3deaf06b2ab281f9f9a742a8961c328ca7cec16e3fd6586d3a5c83fa78f77
  version: 9

rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data:
    description: 'Like paper Fig. 5, from several directions: a 6 s sequence of impulsive
      and constant pushes at the torso (1.0 m) and the head, forward, to the left,
      backward-right, backward and forward-left, each followed by 0.6-1 s before the
      next, then 2.5 s to recover. Sizes stay well within what the upright LQR recovers
      in every direction (README, the 3-D model: 5.75 N s and 12 N sideways at the
      least), so that the bag runs on the upright LQR as well as on the optimised
      tables.'
    duration: '8.1'
    generator: balance-make-bags from push_scenarios_3d.yaml
    pushes: '[{kind: impulse, size: 3.0, height: 1.310698, direction: 0.0, start:
      0.5, duration: 0.1}, {kind: constant, size: 8.0, height: 1.0, direction: -1.570796,
      start: 1.3, duration: 1.0}, {kind: impulse, size: 3.0, height: 1.310698, direction:
      2.356194, start: 3.0, duration: 0.1}, {kind: constant, size: 8.0, height: 1.310698,
      direction: 3.141593, start: 3.8, duration: 1.0}, {kind: impulse, size: 3.0,
      height: 1.0, direction: -0.785398, start: 5.5, duration: 0.1}]'
    recovery: '2.5'
    scenario: 3d_mixed_sequence
    stamps: seconds from the scenario start (push_player shifts them to sim 
      time)
  duration:
    nanoseconds: 7600000000
  files:
  - duration:
      nanoseconds: 7600000000
    message_count: 11
    path: 3d_mixed_sequence_0.mcap
    starting_time:
      nanoseconds_since_epoch: 500000000
  message_count: 11
  relative_file_paths:
  - 3d_mixed_sequence_0.mcap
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

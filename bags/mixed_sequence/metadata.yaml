rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data:
    description: 'Like paper Fig. 5: an 8.5 s sequence of impulsive and constant pushes
      of changing size and height (legs 0.5 m, torso 1.1 m, head), forward and backward,
      each followed by 0.6-1 s before the next, then 4 s to recover. Sizes stay well
      inside what the shipped tables recover (head impulses 11 N·s, head constant
      30 N, torso constant 45 N, legs 60 N).'
    duration: '12.5'
    generator: balance-make-bags from push_scenarios.yaml
    pushes: '[{kind: impulse, size: 5.0, height: 1.4918, direction: 0.0, start: 0.5,
      duration: 0.1}, {kind: constant, size: 20.0, height: 1.1, direction: 3.141593,
      start: 1.5, duration: 1.5}, {kind: impulse, size: 6.0, height: 1.1, direction:
      0.0, start: 3.8, duration: 0.1}, {kind: constant, size: 30.0, height: 0.5, direction:
      0.0, start: 4.6, duration: 1.2}, {kind: constant, size: 15.0, height: 1.4918,
      direction: 3.141593, start: 6.5, duration: 1.0}, {kind: impulse, size: 4.0,
      height: 1.4918, direction: 3.141593, start: 8.4, duration: 0.1}]'
    recovery: '4.0'
    scenario: mixed_sequence
    stamps: seconds from the scenario start (push_player shifts them to sim 
      time)
  duration:
    nanoseconds: 12000000000
  files:
  - duration:
      nanoseconds: 12000000000
    message_count: 13
    path: mixed_sequence_0.mcap
    starting_time:
      nanoseconds_since_epoch: 500000000
  message_count: 13
  relative_file_paths:
  - mixed_sequence_0.mcap
  ros_distro: jazzy
  starting_time:
    nanoseconds_since_epoch: 500000000
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 13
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

rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  duration:
    nanoseconds: 12000000000
  starting_time:
    nanoseconds_since_epoch: 500000000
  message_count: 13
  topics_with_message_count:
    - topic_metadata:
        name: /push/request
        type: geometry_msgs/msg/WrenchStamped
        serialization_format: cdr
        offered_qos_profiles:
          - history: keep_last
            depth: 100
            reliability: reliable
            durability: volatile
            deadline:
              sec: 9223372036
              nsec: 854775807
            lifespan:
              sec: 9223372036
              nsec: 854775807
            liveliness: automatic
            liveliness_lease_duration:
              sec: 9223372036
              nsec: 854775807
            avoid_ros_namespace_conventions: false
        type_description_hash: RIHS01_8dc3deaf06b2ab281f9f9a742a8961c328ca7cec16e3fd6586d3a5c83fa78f77
      message_count: 13
  compression_format: ''
  compression_mode: ''
  relative_file_paths:
    - mixed_sequence_0.mcap
  files:
    - path: mixed_sequence_0.mcap
      starting_time:
        nanoseconds_since_epoch: 500000000
      duration:
        nanoseconds: 12000000000
      message_count: 13
  custom_data:
    scenario: mixed_sequence
    description: 'Like paper Fig. 5: an 8.5 s sequence of impulsive and constant pushes of changing size and height (legs 0.5 m, torso 1.1 m, head), forward and backward, each followed by 0.6-1 s before the next, then 4 s to recover. Sizes stay well inside what the shipped tables recover (head impulses 11 N·s, head constant 30 N, torso constant 45 N, legs 60 N).'
    pushes: '[{kind: impulse, size: 5.0, height: 1.4918, direction: 0.0, start: 0.5, duration: 0.1}, {kind: constant, size: 20.0, height: 1.1, direction: 3.141593, start: 1.5, duration: 1.5}, {kind: impulse, size: 6.0, height: 1.1, direction: 0.0, start: 3.8, duration: 0.1}, {kind: constant, size: 30.0, height: 0.5, direction: 0.0, start: 4.6, duration: 1.2}, {kind: constant, size: 15.0, height: 1.4918, direction: 3.141593, start: 6.5, duration: 1.0}, {kind: impulse, size: 4.0, height: 1.4918, direction: 3.141593, start: 8.4, duration: 0.1}]'
    recovery: '4.0'
    duration: '12.5'
    stamps: seconds from the scenario start (push_player shifts them to sim time)
    generator: balance-make-bags from push_scenarios.yaml
  ros_distro: jazzy

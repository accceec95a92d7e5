rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data:
    description: 'Paper Fig. 3: impulsive pushes at the head of 2.5, 5, 8, 10 and
      11 N·s forward, each followed by 4.4 s to recover.'
    duration: '22.6'
    generator: balance-make-bags from push_scenarios.yaml
    pushes: '[{kind: impulse, size: 2.5, height: 1.4918, direction: 0.0, start: 0.5,
      duration: 0.1}, {kind: impulse, size: 5.0, height: 1.4918, direction: 0.0, start:
      5.0, duration: 0.1}, {kind: impulse, size: 8.0, height: 1.4918, direction: 0.0,
      start: 9.5, duration: 0.1}, {kind: impulse, size: 10.0, height: 1.4918, direction:
      0.0, start: 14.0, duration: 0.1}, {kind: impulse, size: 11.0, height: 1.4918,
      direction: 0.0, start: 18.5, duration: 0.1}]'
    recovery: '4.0'
    scenario: impulse_series
    stamps: seconds from the scenario start (push_player shifts them to sim 
      time)
  duration:
    nanoseconds: 22100000000
  files:
  - duration:
      nanoseconds: 22100000000
    message_count: 11
    path: impulse_series_0.mcap
    starting_time:
      nanoseconds_since_epoch: 500000000
  message_count: 11
  relative_file_paths:
  - impulse_series_0.mcap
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

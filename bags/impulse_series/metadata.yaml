rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  duration:
    nanoseconds: 22100000000
  starting_time:
    nanoseconds_since_epoch: 500000000
  message_count: 11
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
      message_count: 11
  compression_format: ''
  compression_mode: ''
  relative_file_paths:
    - impulse_series_0.mcap
  files:
    - path: impulse_series_0.mcap
      starting_time:
        nanoseconds_since_epoch: 500000000
      duration:
        nanoseconds: 22100000000
      message_count: 11
  custom_data:
    scenario: impulse_series
    description: 'Paper Fig. 3: impulsive pushes at the head of 2.5, 5, 8, 10 and 11 N·s forward, each followed by 4.4 s to recover.'
    pushes: '[{kind: impulse, size: 2.5, height: 1.4918, direction: 0.0, start: 0.5, duration: 0.1}, {kind: impulse, size: 5.0, height: 1.4918, direction: 0.0, start: 5.0, duration: 0.1}, {kind: impulse, size: 8.0, height: 1.4918, direction: 0.0, start: 9.5, duration: 0.1}, {kind: impulse, size: 10.0, height: 1.4918, direction: 0.0, start: 14.0, duration: 0.1}, {kind: impulse, size: 11.0, height: 1.4918, direction: 0.0, start: 18.5, duration: 0.1}]'
    recovery: '4.0'
    duration: '22.6'
    stamps: seconds from the scenario start (push_player shifts them to sim time)
    generator: balance-make-bags from push_scenarios.yaml
  ros_distro: jazzy

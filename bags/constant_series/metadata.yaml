rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  duration:
    nanoseconds: 32000000000
  starting_time:
    nanoseconds_since_epoch: 500000000
  message_count: 9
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
      message_count: 9
  compression_format: ''
  compression_mode: ''
  relative_file_paths:
    - constant_series_0.mcap
  files:
    - path: constant_series_0.mcap
      starting_time:
        nanoseconds_since_epoch: 500000000
      duration:
        nanoseconds: 32000000000
      message_count: 9
  custom_data:
    scenario: constant_series
    description: 'Like paper Fig. 4: constant pushes at the head, each held 4 s, then released with 4 s to recover. The paper''s series is 10, 20, 30, 35 and 40 N; the node suite (estimator in the loop) recovers head constant pushes up to about 22 N, so this series is 6, 10, 15, 20 N (6 N rather than 5 N: the estimator''s onset threshold is 5 N). benchmarks/recovery.py reports the limits.'
    pushes: '[{kind: constant, size: 6.0, height: 1.4918, direction: 0.0, start: 0.5, duration: 4.0}, {kind: constant, size: 10.0, height: 1.4918, direction: 0.0, start: 8.5, duration: 4.0}, {kind: constant, size: 15.0, height: 1.4918, direction: 0.0, start: 16.5, duration: 4.0}, {kind: constant, size: 20.0, height: 1.4918, direction: 0.0, start: 24.5, duration: 4.0}]'
    recovery: '4.0'
    duration: '32.5'
    stamps: seconds from the scenario start (push_player shifts them to sim time)
    generator: balance-make-bags from push_scenarios.yaml
  ros_distro: jazzy

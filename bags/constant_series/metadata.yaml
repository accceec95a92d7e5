rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data:
    description: "Like paper Fig. 4: constant pushes at the head, each held 4 s, then
      released with 4 s to recover. The paper's series is 10, 20, 30, 35 and 40 N;
      the node suite (estimator in the loop) recovers head constant pushes up to 31.5
      N (35 N topples it, and 40 N is past even the push-known-at-once controller's
      physical limit, 39 N), so this series stops at 30 N: 6, 10, 15, 20, 25, 30 N
      (6 N rather than 5 N: the estimator's onset threshold is 5 N). benchmarks/recovery.py
      reports the limits."
    duration: '48.5'
    generator: balance-make-bags from push_scenarios.yaml
    pushes: '[{kind: constant, size: 6.0, height: 1.4918, direction: 0.0, start: 0.5,
      duration: 4.0}, {kind: constant, size: 10.0, height: 1.4918, direction: 0.0,
      start: 8.5, duration: 4.0}, {kind: constant, size: 15.0, height: 1.4918, direction:
      0.0, start: 16.5, duration: 4.0}, {kind: constant, size: 20.0, height: 1.4918,
      direction: 0.0, start: 24.5, duration: 4.0}, {kind: constant, size: 25.0, height:
      1.4918, direction: 0.0, start: 32.5, duration: 4.0}, {kind: constant, size:
      30.0, height: 1.4918, direction: 0.0, start: 40.5, duration: 4.0}]'
    recovery: '4.0'
    scenario: constant_series
    stamps: seconds from the scenario start (push_player shifts them to sim 
      time)
  duration:
    nanoseconds: 48000000000
  files:
  - duration:
      nanoseconds: 48000000000
    message_count: 13
    path: constant_series_0.mcap
    starting_time:
      nanoseconds_since_epoch: 500000000
  message_count: 13
  relative_file_paths:
  - constant_series_0.mcap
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

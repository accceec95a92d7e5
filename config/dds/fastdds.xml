<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS profile of balance_ros (loaded by every balance_ros process unless
  FASTDDS_DEFAULT_PROFILES_FILE or FASTRTPS_DEFAULT_PROFILES_FILE is already set; docs/nodes.md "DDS").

  A reliable reader delivers in order: one sample it missed (a shared-memory port full while the
  process was starved of CPU) holds back every later one until the writer's next HEARTBEAT makes the
  reader ask for it again. Fast DDS heartbeats every 3 s by default, longer than a short run, so the
  recorder of a 2 s CI run lost its last 1.2 s of commands at shutdown. A 50 ms heartbeat bounds that
  stall to about 50 ms, at the cost of one small submessage per writer and reader pair every 50 ms.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_writer profile_name="balance_ros_writer" is_default_profile="true">
    <times>
      <heartbeat_period>
        <sec>0</sec>
        <nanosec>50000000</nanosec>
      </heartbeat_period>
    </times>
  </data_writer>
</profiles>

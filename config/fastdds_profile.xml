<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS settings of every bpo_ros process (the nodes, and the scripts, tests and
  benchmarks that talk to them): bpo_ros.cli.ros_domain.use_fastdds_profile points
  FASTRTPS_DEFAULT_PROFILES_FILE here unless the environment already names a file.

  A reliable writer repairs a lost sample on its next heartbeat. Fast DDS's default period,
  3 s, made BUSY answers of a burst arrive 3 s late: twenty 72 kB requests written at once
  from one process overfill its 512 kB shared-memory segment, and the requests that did
  not fit reached the planner on the next heartbeat (bench/service_burst.py,
  one participant of 20 clients: slowest BUSY 3.0 s with the default period, 0.2 s with
  this one). A reliable writer heartbeats while a sample of it is unacknowledged (the
  RTPS design; the extra traffic at rest was not measured here).

  Nothing else is changed: transports, discovery (ROS_AUTOMATIC_DISCOVERY_RANGE) and the
  QoS that ROS sets are the rmw's.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_writer profile_name="bpo_ros_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod>
        <sec>0</sec>
        <nanosec>100000000</nanosec>
      </heartbeatPeriod>
    </times>
  </data_writer>
</profiles>

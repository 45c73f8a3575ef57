<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS reliability timing for huygens_ros (every entry point points
  FASTDDS_DEFAULT_PROFILES_FILE here unless the variable is set).  The lockstep waits on
  single messages: a lost one is repaired only after the writer's next heartbeat, so Fast
  DDS's default heartbeat period (3 s) makes each lost sample cost seconds.  Samples are lost
  on a network, and on loopback too when a burst (a host of many clocks, a player, a
  catch-up) fills a reader's shared-memory port.  A short period, and answering heartbeats
  and NACKs at once, repairs a loss within about one period; the heartbeats are only sent
  while a sample is unacknowledged.  README "Network" and "Two hosts" have the
  measurements.  The QoS policies themselves (reliable, depth, durability, liveliness) stay
  the nodes' own (ros/qos.py).
-->
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <data_writer profile_name="huygens_ros_writer" is_default_profile="true">
      <times>
        <heartbeat_period><sec>0</sec><nanosec>20000000</nanosec></heartbeat_period>
        <nack_response_delay><sec>0</sec><nanosec>0</nanosec></nack_response_delay>
      </times>
    </data_writer>
    <data_reader profile_name="huygens_ros_reader" is_default_profile="true">
      <times>
        <heartbeat_response_delay><sec>0</sec><nanosec>0</nanosec></heartbeat_response_delay>
      </times>
    </data_reader>
  </profiles>
</dds>

<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS on loopback for huygens_ros: UDPv4 on 127.0.0.1 and nothing else, discovery by
  unicast to this host's well-known ports (no multicast).  Every entry point points
  FASTDDS_DEFAULT_PROFILES_FILE here, with ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT, when
  the range asked for is LOCALHOST (the default), the RMW is Fast DDS and no profile of the
  user's is set.  rmw_fastrtps's own LOCALHOST mode is the same, plus Fast DDS's shared-memory
  transport, which it adds whatever a profile says.  That transport is left out:
  its recovery of a port whose reader stalls past one second can hang the sender
  (eProsima/Fast-DDS#6485; a stalled reader is what the trust tests make), a process killed
  leaves its segments in /dev/shm for good (about 0.5 MB each), and a hang in it was measured
  here at teardown.  README "Network" has the measurements.
-->
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>huygens_ros_loopback</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList><address>127.0.0.1</address></interfaceWhiteList>
        <!-- participants a node looks for on this host: a 32-clock run of one process each,
             its photogate, analyzer, scene, live view, and a few listeners -->
        <maxInitialPeersRange>64</maxInitialPeersRange>
        <!-- a burst of small datagrams (a player, a catch-up) overflows the kernel's default
             buffer of 208 KB within a few hundred; each loss waits for a heartbeat (3 s).
             The kernel caps this at net.core.rmem_max / wmem_max. -->
        <sendBufferSize>4194304</sendBufferSize>
        <receiveBufferSize>4194304</receiveBufferSize>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="huygens_ros_loopback" is_default_profile="true">
      <rtps>
        <useBuiltinTransports>false</useBuiltinTransports>
        <userTransports><transport_id>huygens_ros_loopback</transport_id></userTransports>
        <builtin>
          <metatrafficUnicastLocatorList>
            <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
          </metatrafficUnicastLocatorList>
          <initialPeersList>
            <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
          </initialPeersList>
        </builtin>
      </rtps>
    </participant>
  </profiles>
</dds>

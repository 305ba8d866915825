<?xml version="1.0" encoding="UTF-8" ?>
<!--
  flap_ros localhost-only Fast DDS profile.
  Every DDS socket of a flap_ros process binds to 127.0.0.1; shared memory carries same-host
  data; no multicast; the only discovery peer is 127.0.0.1. Use it with
    FASTDDS_DEFAULT_PROFILES_FILE=<this file>
    FASTRTPS_DEFAULT_PROFILES_FILE=<this file>
    ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT   (otherwise rmw_fastrtps overrides the transports)
  flap_ros.ros.dds_env.dds_environment() builds exactly that environment.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>flap_udp_loopback</transport_id>
      <type>UDPv4</type>
      <!-- Unicast-only discovery announces to the initial peer's ports of participant ids
           0 .. maxInitialPeersRange-1 (Fast DDS default 4). A flap_ros run has 5 node processes
           plus tools and tests; with the default, 8 participants on this host were measured not to
           discover each other. 32 covers any flap_ros graph on one machine. -->
      <maxInitialPeersRange>32</maxInitialPeersRange>
      <interfaceWhiteList>
        <address>127.0.0.1</address>
      </interfaceWhiteList>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>flap_shm</transport_id>
      <type>SHM</type>
      <!-- Larger than Fast DDS's defaults (512 kB segment, 512-descriptor port queue): a participant's port
           queue is shared by every writer it receives from, so a burst of the visualizer's 10 kB marker
           arrays into the recorder overflowed it and dropped other topics' samples (reliable ones are
           repaired only at the writer's next heartbeat, after short runs end). docs/visualization.md -->
      <segment_size>8388608</segment_size>
      <port_queue_capacity>8192</port_queue_capacity>
    </transport_descriptor>
  </transport_descriptors>

  <participant profile_name="flap_ros_localhost" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>flap_udp_loopback</transport_id>
        <transport_id>flap_shm</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
      <builtin>
        <metatrafficUnicastLocatorList>
          <locator>
            <udpv4>
              <address>127.0.0.1</address>
            </udpv4>
          </locator>
        </metatrafficUnicastLocatorList>
        <initialPeersList>
          <locator>
            <udpv4>
              <address>127.0.0.1</address>
            </udpv4>
          </locator>
        </initialPeersList>
      </builtin>
      <!-- No defaultUnicastLocatorList: with one given (a UDPv4 127.0.0.1 locator, as before) Fast DDS announces
           only that locator for user data, so every sample went over UDP loopback and the SHM transport carried
           nothing (profiled: sendto in the physics' publish path). Left to the transports, the UDP transport's
           default locator is its whitelisted 127.0.0.1 and the SHM transport adds its own: samples between
           processes of this host go through shared memory (docs/speed.md: about 3x less CPU per sample for
           the writer and 2x for each reader). -->
    </rtps>
  </participant>
</profiles>

<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile of a one-host suite: UDP on the loopback interface only, no shared memory.

  Why: with Fast DDS's shared-memory transport a process that opens another participant's
  port runs a health check of that port's listeners, and when they have not answered since
  the last check it sleeps a third of healthy_check_timeout_ms (333 ms by default) while
  holding a lock the process's writers need (eProsima/Fast-DDS#6535). Here that blocked a
  100 Hz publish() for 324-337 ms, 1-4 times in six joins of a reader, about 3 s after a
  participant appeared (docs/design.md §8; segment-lift bench-dds-joins). With a bare node
  started every 4 s beside a real-time lift, the separate-process loop missed 161 commands
  and FAULTed; the composed plant lost 31-95 periods (320-330 ms gaps). Over this profile no
  gap exceeded 20 ms.

  What it gives: discovery by unicast to 127.0.0.1 (the initial peers, no multicast), data by
  UDP on 127.0.0.1: the reach of ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST. rmw_fastrtps sets
  its own transports under LOCALHOST (shared memory included, whatever this file says), so it
  is used with ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET, where rmw keeps the profile's
  (tools/dds_transport.py). Interoperates with LOCALHOST and SUBNET participants on this host.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>segment_lift_loopback_udp</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList>
          <address>127.0.0.1</address>
        </interfaceWhiteList>
        <!-- the initial peer 127.0.0.1 names no port: participant ids 0..31 are tried (Fast
             DDS's default is 4: a suite has 7-12 processes, and two participants above id 3
             would never hear each other) -->
        <maxInitialPeersRange>32</maxInitialPeersRange>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="segment_lift_loopback_udp" is_default_profile="true">
      <rtps>
        <builtin>
          <!-- A participant hears one that was there before it at that one's next announcement
               (its first ones were sent before the newcomer listened): every 3 s after Fast
               DDS's 5 initial ones at 100 ms by default. Measured 2026-12-25 (plant's first
               step after every node was visible, lockstep): by default 2 of 16 composed starts
               took 3.19 s, the separate ones 3.0-3.1 s in a bench; announcing every 1 s, 2 of
               16 composed starts took 1.12-1.15 s and 4 of 5 separate ones 1.05-1.14 s; with
               30 initial announcements too (3 s of them, while the launcher starts the
               processes one after another) 5 of 5 separate starts took 0.17-0.31 s, and 4 of
               8 composed ones still 1.04-1.18 s (the launcher's own participant, up long
               before, is heard at its next announcement); chosen on short_lift, checked on
               bench_loaded: separate 0.18-0.35 s (5 of 5), composed 0.16-0.30 s (3 of 5) and
               1.13-1.16 s (2 of 5). The cost, not measured: a small
               datagram to each of the 32 initial-peer ports per announcement. -->
          <discovery_config>
            <initialAnnouncements>
              <count>30</count>
              <period><nanosec>100000000</nanosec></period>
            </initialAnnouncements>
            <leaseAnnouncement><sec>1</sec></leaseAnnouncement>
          </discovery_config>
          <metatrafficUnicastLocatorList>
            <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
          </metatrafficUnicastLocatorList>
          <initialPeersList>
            <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
          </initialPeersList>
        </builtin>
        <userTransports>
          <transport_id>segment_lift_loopback_udp</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>

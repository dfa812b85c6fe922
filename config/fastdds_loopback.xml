<?xml version="1.0" encoding="UTF-8"?>
<!--
  Copyright 2026 hand_kinematics contributors
  SPDX-License-Identifier: Apache-2.0

  Fast DDS profile that keeps all ROS 2 traffic on the loopback interface (127.0.0.1).
  Exported as FASTDDS_DEFAULT_PROFILES_FILE by
  scripts/ros_env.sh and test/conftest.py. It is the second guard next to
  ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST: the built-in transports (UDP on every interface,
  shared memory) are replaced by one UDPv4 transport allowed on 127.0.0.1 only. With
  ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, rmw_fastrtps then appends a shared-memory transport
  (data between local processes goes through it) and an idle UDPv4 one: see
  docs/ros_on_pip_notes.md, "How the two guards combine".
-->
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>hand_kinematics_udp_loopback</transport_id>
        <type>UDPv4</type>
        <interfaces>
          <allowlist>
            <interface name="127.0.0.1" netmask_filter="OFF"/>
          </allowlist>
        </interfaces>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="hand_kinematics_loopback" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>hand_kinematics_udp_loopback</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>

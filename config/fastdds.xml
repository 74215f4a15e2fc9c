<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile of unicycle_tracking's runs (Fast DDS 2.x, ROS 2 Jazzy's rmw_fastrtps_cpp).

  Opt-in, for `unicycle-tracking run` and `ros2 run` alike: export it before starting them,
    export FASTRTPS_DEFAULT_PROFILES_FILE=$(ros2 pkg prefix unicycle_tracking)/share/unicycle_tracking/config/fastdds.xml
  It is not the default: with it, discovery orders events as the suite had not seen (a
  plant that knew a cmd_vel publisher before its node name), and those paths are not yet
  all hardened (bench/README.md).

  What it changes, and why (bench/README.md, "Lockstep's slow mode"): a participant announces
  itself every 0.25 s instead of every 3 s. Two participants that miss each other's first
  announcements (processes started a few hundred milliseconds apart) otherwise discover
  each other only at the next periodic one, up to 3 s later: measured here, the bring-up of
  `run curvilinear` took 2.4-5.2 s before the first step with the default, 2.5-3.2 s with
  this file. Nothing else is set: transports, QoS and discovery range stay rmw's.
-->
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <participant profile_name="unicycle_tracking_participant" is_default_profile="true">
      <rtps>
        <builtin>
          <discovery_config>
            <leaseAnnouncement>
              <sec>0</sec>
              <nanosec>250000000</nanosec>
            </leaseAnnouncement>
          </discovery_config>
        </builtin>
      </rtps>
    </participant>
  </profiles>
</dds>

<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS settings of the pipeline's processes. Every node and tool of this package sets
  FASTRTPS_DEFAULT_PROFILES_FILE to this file unless the user has set it.

  - Participants announce themselves every 250 ms instead of every 3 s. A process that was
    started earlier (e.g. the recorder) otherwise learns of a newcomer only at its next
    announcement, up to 3 s later, and misses what the newcomer published meanwhile.
  - Reliable writers send heartbeats every 50 ms instead of every 3 s, so a sample lost on a
    busy machine (a full socket or shared-memory buffer) is repaired within a few steps,
    before a KEEP_LAST history of a kHz topic has overwritten it.

  QoS itself (reliability, durability, depth) stays in the code (ros_interface.py).
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="biped_default_participant" is_default_profile="true">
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
  <data_writer profile_name="biped_default_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod>
        <sec>0</sec>
        <nanosec>50000000</nanosec>
      </heartbeatPeriod>
    </times>
  </data_writer>
</profiles>

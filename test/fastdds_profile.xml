<?xml version="1.0" encoding="UTF-8" ?>
<!-- The tests' Fast DDS defaults (test/conftest.py points FASTRTPS_DEFAULT_PROFILES_FILE here
     unless it is set already): writers send a heartbeat every 100 ms instead of every 3 s, so a
     reader acknowledges what it got within that. The plant node waits (at most 0.5 s) at
     shutdown until its reliable subscribers have acknowledged everything; with the 3 s default
     every plant stop beside a test's listener took that whole wait. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_writer profile_name="servo_backlash_tests" is_default_profile="true">
    <times>
      <heartbeatPeriod><sec>0</sec><nanosec>100000000</nanosec></heartbeatPeriod>
    </times>
  </data_writer>
</profiles>

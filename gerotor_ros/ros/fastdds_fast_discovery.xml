<?xml version="1.0" encoding="UTF-8"?>
<!-- Fast discovery between processes on one host: participants announce themselves every
     100 ms at start-up and every 500 ms after, so a node and a test client find each other
     in a few hundred milliseconds instead of the default 1-3 s. -->
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <participant profile_name="gerotor_fast_discovery" is_default_profile="true">
      <rtps>
        <builtin>
          <discovery_config>
            <leaseDuration>
              <sec>5</sec>
            </leaseDuration>
            <leaseAnnouncement>
              <sec>0</sec>
              <nanosec>500000000</nanosec>
            </leaseAnnouncement>
            <initialAnnouncements>
              <count>10</count>
              <period>
                <sec>0</sec>
                <nanosec>100000000</nanosec>
              </period>
            </initialAnnouncements>
          </discovery_config>
        </builtin>
      </rtps>
    </participant>
  </profiles>
</dds>

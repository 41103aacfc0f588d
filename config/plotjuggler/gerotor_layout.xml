<?xml version="1.0" encoding="UTF-8"?>
<root>
 <tabbed_widget name="Main Window" parent="main_window">
  <Tab tab_name="gerotor" containers="1">
   <Container>
    <DockSplitter orientation="-" sizes="0.5;0.5" count="2">
      <DockArea name="...">
        <plot mode="TimeSeries" style="Lines">
        <curve name="/gerotor/band_rms/accel_x/rms_overall_m_s2/position" color="#1f77b4"/>
        <curve name="/gerotor/band_rms/accel_x/rms1_m_s2/position" color="#ff7f0e"/>
        <curve name="/gerotor/band_rms/accel_x/rms2_m_s2/position" color="#2ca02c"/>
        </plot>
      </DockArea>
      <DockArea name="...">
        <plot mode="TimeSeries" style="Lines">
        <curve name="/gerotor/monitor/accel_x/hf_cavitation_index/position" color="#d62728"/>
        <curve name="/gerotor/monitor/accel_x/hf_impact_index/position" color="#9467bd"/>
        </plot>
      </DockArea>
    </DockSplitter>
   </Container>
  </Tab>
  <currentTabIndex index="0"/>
 </tabbed_widget>
 <use_relative_time_offset enabled="1"/>
 <Plugins>
  <plugin ID="ROS2 Topic Subscriber">
   <use_header_stamp value="true"/>
   <selected_topics>
    <topic name="/gerotor/band_rms/accel_x"/>
    <topic name="/gerotor/monitor/accel_x"/>
   </selected_topics>
  </plugin>
 </Plugins>
</root>

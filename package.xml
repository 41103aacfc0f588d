<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>gerotor_ros</name>
  <version>0.1.0</version>
  <description>
    Condition monitoring of gerotor lubrication pumps driven through an idle gear set:
    dynamic model, simulated and real DAQ sources, order tracking and TSA, band RMS,
    cavitation and backlash-impact alerts, bag recording and offline replay.
  </description>
  <maintainer email="gerotor-ros@example.com">gerotor_ros developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <!-- Bags: rosbags has a pip key; mcap-ros2-support's pip key brings mcap with it. -->
  <exec_depend>python3-rosbags-pip</exec_depend>
  <exec_depend>mcap-ros2-support</exec_depend>
  <!-- Real sources: MAT v7.3 files, the serial encoder, sound cards. -->
  <exec_depend>python3-h5py</exec_depend>
  <exec_depend>python3-serial</exec_depend>
  <exec_depend>python3-sounddevice-pip</exec_depend>
  <!-- No rosdep key (rosdistro python.yaml, checked 2026-12): soundfile (WAV/FLAC), npTDMS
       (TDMS), nidaqmx (NI-DAQmx back end). Left to pip as well: dask, distributed, pyarrow
       (gerotor fleet only). Install what you use with pip: README, "Platform". -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

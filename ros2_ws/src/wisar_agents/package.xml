<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>wisar_agents</name>
  <version>0.1.0</version>
  <description>UAV and UGV behaviours (search, track, intercept, identify, return) and their ROS 2 nodes.</description>
  <maintainer email="maintainers@wisar.invalid">WiSAR planner maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>wisar_msgs_py</exec_depend>
  <exec_depend>wisar_coordinator</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

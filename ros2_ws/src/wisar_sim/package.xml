<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>wisar_sim</name>
  <version>0.1.0</version>
  <description>Ground-truth world, headless mission engine, comparison and replay tools, and the simulated-world ROS 2 node.</description>
  <maintainer email="maintainers@wisar.invalid">WiSAR planner maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>wisar_msgs_py</exec_depend>
  <exec_depend>wisar_coordinator</exec_depend>
  <exec_depend>wisar_agents</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosidl_adapter</exec_depend>
  <exec_depend>python3-aiohttp</exec_depend>
  <!-- mcap and mcap-ros2-support have no rosdep key: pip (requirements.txt) -->

  <test_depend>python3-pytest</test_depend>
  <!-- rosbags and playwright have no rosdep key: pip (requirements.txt) -->

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

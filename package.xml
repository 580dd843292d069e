<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>pneumatic_arc</name>
  <version>0.5.0</version>
  <description>Adaptive robust pressure control (ARC) with a Kalman filter for a pneumatic cylinder chamber, after Cao, Zhu, Tao and Yao, with a simulated rig, a fair PID and offline evaluation.</description>
  <maintainer email="dev@pneumatic-arc.invalid">pneumatic_arc developers</maintainer>
  <license>Apache-2.0</license>

  <depend>rclpy</depend>
  <depend>std_msgs</depend>
  <depend>sensor_msgs</depend>
  <depend>rosgraph_msgs</depend>
  <depend>diagnostic_msgs</depend>
  <depend>rcl_interfaces</depend>
  <depend>pneumatic_arc_msgs</depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

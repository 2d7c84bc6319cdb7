<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>needle_robot_sim</name>
  <version>0.1.0</version>
  <description>Simulated 5-DOF double-parallelogram needle-insertion robot in soft tissue (distributed LuGre friction, tissue motion, puncture, cutting, relaxation) publishing encoder joint states, a 6-axis wrench and the ground truth.</description>
  <maintainer email="maintainers@needle-force.dev">Needle suite maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>needle_msgs</exec_depend>
  <!-- the parameter schema, node plumbing, diagnostics and robot geometry the suite shares -->
  <exec_depend>needle_common</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-numba</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

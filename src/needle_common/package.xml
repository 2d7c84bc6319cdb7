<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>needle_common</name>
  <version>0.1.0</version>
  <description>What the needle suite's packages share: the parameter schema and parameter files, rclpy node plumbing (parameters, --help, QoS, spin), input accounting and /diagnostics, the robot's geometry as data, the ros2 CLI fallback's graph commands.</description>
  <maintainer email="maintainers@needle-force.dev">Needle suite maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>needle_force_estimator</name>
  <version>0.1.0</version>
  <description>Real-time needle force separation: fast/slow high-gain velocity observers, distributed LuGre friction (Models I, II, III-A, III-B, Karnopp), tip cutting force; MCAP bag recording, replay, offline processing and Rerun views.</description>
  <maintainer email="maintainers@needle-force.dev">Needle suite maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>action_msgs</exec_depend>
  <exec_depend>needle_msgs</exec_depend>
  <exec_depend>needle_common</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-dask</exec_depend>
  <!-- imported too, on PyPI without a rosdep key (requirements.txt pins them):
       rosbags, mcap, mcap-ros2-support (bag reading and writing), rerun-sdk (rerun_view),
       distributed (process_bag over many bags) -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

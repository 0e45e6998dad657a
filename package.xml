<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>biastar_ms_ros</name>
  <version>0.1.0</version>
  <description>
    BiA*-MS global planner (Zhang and An): optimized bidirectional A*, critical node
    retention and minimum snap smoothing on a 2D occupancy grid, as a ROS 2 Python package.
  </description>
  <maintainer email="dev@biastar-ms-ros.invalid">biastar_ms_ros developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <!-- managed_planner (lifecycle services) and the launch file. -->
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <!-- The Nav2 planner-server interface (actions, is_path_valid) and tf for its start and frames.
       The pip route builds nav2_msgs and tf2_msgs from interfaces/ instead (scripts/env.sh). -->
  <exec_depend>nav2_msgs</exec_depend>
  <exec_depend>tf2_ros</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- Compiled hot loops (numba nopython kernels). -->
  <exec_depend>python3-numba</exec_depend>
  <!-- Figures: the demo PNG, the PNG option of biastar-plan, the benchmark report. -->
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- pip: osqp. rosdistro has no such key: it is defined in rosdep/biastar_ms_ros.yaml of this
       repository (register it as README says); Ubuntu 24.04 has no apt package. -->
  <exec_depend>python3-osqp-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

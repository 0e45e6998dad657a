<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>nav2_msgs</name>
  <version>1.3.13</version>
  <description>
    The three interfaces of Nav2 Jazzy's nav2_msgs that a planner server serves
    (ComputePathToPose, ComputePathThroughPoses, IsPathValid), copied field for field from
    ros-navigation/navigation2 branch jazzy, so that their type hashes equal upstream's. Built
    by scripts/env.sh into .venv on the pip route only; an apt install of ROS uses the real
    ros-jazzy-nav2-msgs instead.
  </description>
  <maintainer email="dev@biastar-ms-ros.invalid">biastar_ms_ros developers</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>

  <depend>builtin_interfaces</depend>
  <depend>std_msgs</depend>
  <depend>geometry_msgs</depend>
  <depend>nav_msgs</depend>
  <depend>action_msgs</depend>

  <exec_depend>rosidl_default_runtime</exec_depend>

  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>

<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>tf2_msgs</name>
  <version>0.36.4</version>
  <description>
    TFMessage of geometry2 Jazzy's tf2_msgs (the type of /tf and /tf_static), copied field for
    field from ros2/geometry2 branch jazzy, so that its type hash equals upstream's. Built by
    scripts/env.sh into .venv on the pip route only; an apt install of ROS uses the real
    ros-jazzy-tf2-msgs instead.
  </description>
  <maintainer email="dev@biastar-ms-ros.invalid">biastar_ms_ros developers</maintainer>
  <license>BSD</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>

  <depend>builtin_interfaces</depend>
  <depend>geometry_msgs</depend>

  <exec_depend>rosidl_default_runtime</exec_depend>

  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>

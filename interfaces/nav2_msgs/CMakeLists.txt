# The planner-server subset of Nav2 Jazzy's nav2_msgs (see package.xml). Built by
# interfaces/build.py on the pip route; the .action/.srv files are upstream's, unchanged.
cmake_minimum_required(VERSION 3.5)
project(nav2_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(nav_msgs REQUIRED)
find_package(action_msgs REQUIRED)

# Python only by default: the pip route has no C++ users, and without the four C++ generators
# the build takes about half the time. -DBIASTAR_INTERFACES_CPP=ON keeps them.
option(BIASTAR_INTERFACES_CPP "also generate the C++ interfaces and type supports" OFF)
if(NOT BIASTAR_INTERFACES_CPP)
  list(FILTER AMENT_EXTENSIONS_rosidl_generate_idl_interfaces EXCLUDE REGEX "_cpp:")
endif()

rosidl_generate_interfaces(${PROJECT_NAME}
  "srv/IsPathValid.srv"
  "action/ComputePathToPose.action"
  "action/ComputePathThroughPoses.action"
  DEPENDENCIES builtin_interfaces geometry_msgs std_msgs action_msgs nav_msgs
)

ament_export_dependencies(rosidl_default_runtime)

ament_package()

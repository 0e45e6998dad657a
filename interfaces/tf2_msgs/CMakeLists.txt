# TFMessage of geometry2 Jazzy's tf2_msgs (see package.xml). Built by
# interfaces/build.py on the pip route; the .msg file is upstream's, unchanged.
cmake_minimum_required(VERSION 3.5)
project(tf2_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(geometry_msgs REQUIRED)

# Python only by default: the pip route has no C++ users, and without the four C++ generators
# the build takes about half the time. -DBIASTAR_INTERFACES_CPP=ON keeps them.
option(BIASTAR_INTERFACES_CPP "also generate the C++ interfaces and type supports" OFF)
if(NOT BIASTAR_INTERFACES_CPP)
  list(FILTER AMENT_EXTENSIONS_rosidl_generate_idl_interfaces EXCLUDE REGEX "_cpp:")
endif()

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TFMessage.msg"
  DEPENDENCIES builtin_interfaces geometry_msgs
)

ament_package()

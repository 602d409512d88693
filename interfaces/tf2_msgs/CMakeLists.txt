# From ros2/geometry2 jazzy (0.36.4), tf2_msgs/CMakeLists.txt, reduced to TFMessage.
cmake_minimum_required(VERSION 3.5)
project(tf2_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TFMessage.msg"
  DEPENDENCIES geometry_msgs
)

ament_package()

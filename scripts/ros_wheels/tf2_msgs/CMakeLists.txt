# tf2_msgs' two messages (geometry2 jazzy, tf2_msgs/msg), built with rosidl into a pip-route venv only,
# because no wheel carries tf2_msgs: scripts/build_ros_interfaces.sh builds this package when no tf2_msgs is
# importable (an apt install's ros-jazzy-tf2-msgs is then used instead, never shadowed). Its service and
# action (FrameGraph, LookupTransform) are left out: nothing here calls them. The message definitions are
# upstream's, so the RIHS01 hashes are the real tf2_msgs' (tests/test_ros_wheels.py checks them).
cmake_minimum_required(VERSION 3.12)
project(tf2_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  msg/TF2Error.msg
  msg/TFMessage.msg
  DEPENDENCIES geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()

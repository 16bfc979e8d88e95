cmake_minimum_required(VERSION 3.12)
project(lilo_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)

# Every interface file of the package; lilo_common's ROS-less typestore reads the same files.
# CONFIGURE_DEPENDS re-runs the glob on every build, so a .msg added later is generated without a clean
# rebuild (a plain glob is evaluated once, when colcon first configures the package).
file(GLOB _msg_files CONFIGURE_DEPENDS RELATIVE "${CMAKE_CURRENT_SOURCE_DIR}" "${CMAKE_CURRENT_SOURCE_DIR}/msg/*.msg")
file(GLOB _srv_files CONFIGURE_DEPENDS RELATIVE "${CMAKE_CURRENT_SOURCE_DIR}" "${CMAKE_CURRENT_SOURCE_DIR}/srv/*.srv")
list(SORT _msg_files)
list(SORT _srv_files)

rosidl_generate_interfaces(${PROJECT_NAME}
  ${_msg_files}
  ${_srv_files}
  DEPENDENCIES builtin_interfaces std_msgs geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()

<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>lilo_bringup</name>
  <version>0.1.0</version>
  <description>Graph wiring: the in-process graph runner, regression-bag recording, bringup helpers.</description>
  <maintainer email="maintainers@lilodriver.org">LiloDriver maintainers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>lilo_common</exec_depend>
  <exec_depend>lilo_perception</exec_depend>
  <exec_depend>lilo_encoder</exec_depend>
  <exec_depend>lilo_memory</exec_depend>
  <exec_depend>lilo_reasoner</exec_depend>
  <exec_depend>lilo_planner</exec_depend>
  <exec_depend>lilo_sim_bridge</exec_depend>
  <!-- scripts/bringup.sh: `ros2 run` per node, `ros2 bag record -s mcap` -->
  <exec_depend>ros2run</exec_depend>
  <exec_depend>ros2bag</exec_depend>
  <exec_depend>rosbag2_storage_mcap</exec_depend>
  <!-- Python libraries that rosdep installs from Ubuntu (keys of rosdistro/rosdep/python.yaml) -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <!-- pip part (no Ubuntu package at the pinned version; requirements.txt, docs/deploy.md): torch -->
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>lilo_memory</name>
  <version>0.1.0</version>
  <description>Scenario memory bank, clustering and planner generation; memory node.</description>
  <maintainer email="maintainers@lilodriver.org">LiloDriver maintainers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>lilo_msgs</exec_depend>
  <exec_depend>lilo_common</exec_depend>
  <exec_depend>lilo_perception</exec_depend>
  <exec_depend>lilo_encoder</exec_depend>
  <exec_depend>lilo_planner</exec_depend>
  <exec_depend>lilo_sim_bridge</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <!-- Python libraries that rosdep installs from Ubuntu (keys of rosdistro/rosdep/python.yaml) -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-sklearn</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <!-- pip part (no Ubuntu package at the pinned version; requirements.txt, docs/deploy.md): faiss-cpu -->
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>lilo_bringup</name>
  <version>0.1.0</version>
  <description>Graph wiring: the in-process graph runner, regression-bag recording, bringup helpers.</description>
  <maintainer email="maintainers@lilodriver.org">LiloDriver maintainers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>lilo_common</exec_depend>
  <exec_depend>lilo_perception</exec_depend>
  <exec_depend>lilo_encoder</exec_depend>
  <exec_depend>lilo_planner</exec_depend>
  <exec_depend>lilo_sim_bridge</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

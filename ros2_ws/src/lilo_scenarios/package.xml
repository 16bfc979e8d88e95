<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>lilo_scenarios</name>
  <version>0.1.0</version>
  <description>The synthetic nuPlan-format benchmark: generator, hard-split selection, scene renderer, lilo data. Offline tooling, never needed on a vehicle.</description>
  <maintainer email="maintainers@lilodriver.org">LiloDriver maintainers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>lilo_common</exec_depend>
  <!-- Python libraries that rosdep installs from Ubuntu (keys of rosdistro/rosdep/python.yaml) -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-shapely</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <!-- pip part (no Ubuntu package at the pinned version; requirements.txt, docs/deploy.md): numba -->
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

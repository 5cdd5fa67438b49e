<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <!-- NavigateToPose only, for tests of switcher_node's goal_output action where nav2_msgs
       is not installable (it is not on PyPI): tools/build_nav2_msgs.py builds it into the
       venv. A ROS install uses the real nav2_msgs (ros-jazzy-nav2-msgs); COLCON_IGNORE
       keeps colcon from building this one. See NOTICE. -->
  <name>nav2_msgs</name>
  <version>1.3.13</version>
  <description>Nav2's NavigateToPose action (navigation2, branch jazzy), built alone</description>
  <maintainer email="rsr-ros@example.com">rsr_ros developers</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>

  <depend>builtin_interfaces</depend>
  <depend>geometry_msgs</depend>
  <depend>action_msgs</depend>

  <exec_depend>rosidl_default_runtime</exec_depend>

  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>

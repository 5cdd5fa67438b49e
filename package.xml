<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>rsr_ros</name>
  <version>0.1.0</version>
  <description>Near-optimal reactive synthesis with runtime information: verified GR(1) strategies switched at runtime by belief, with Theorem-1 bounds.</description>
  <maintainer email="rsr-ros@example.com">rsr_ros developers</maintainer>
  <license>Apache-2.0</license>

  <!-- Every key below resolves with rosdep (ros/rosdistro: jazzy/distribution.yaml,
       rosdep/base.yaml, rosdep/python.yaml); requirements.txt pins the same for PyPI. -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <!-- The message packages: the only ones whose types the player, the recorder and
       replay resolve (rsr_ros.logs.msgdefs.MESSAGE_PACKAGES; test_package checks it). -->
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-rich</exec_depend>
  <!-- pip keys of rosdep/python.yaml (no distro packages exist) -->
  <exec_depend>python3-filterpy-pip</exec_depend>
  <exec_depend>python3-pybullet-pip</exec_depend>
  <!-- mcap-ros2-support installs the mcap library it is built on -->
  <exec_depend>mcap-ros2-support</exec_depend>
  <!-- dd (symbolic GR(1) backend) and omega (rsr bench - -gr1) have no rosdep key:
       requirements.txt installs them -->

  <test_depend>ament_copyright</test_depend>
  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>
  <!-- the independent reader the log tests check rsr_ros's MCAP files with -->
  <test_depend>python3-rosbags-pip</test_depend>
  <!-- the real NavigateToPose for the goal_output action tests (a PyPI venv builds Nav2's
       own definition instead: tools/nav2_msgs, docs/ros.md) -->
  <test_depend>nav2_msgs</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

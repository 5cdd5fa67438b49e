<?xml version="1.0"?>
<!-- TurtleBot3-Burger-like differential drive for the rsr_ros simulator (pybullet).
     base_link sits at wheel-axle height (0.033 m above the floor); x forward, y left.
     Wheel radius 0.033 m, wheel separation 0.160 m, body radius 0.105 m, two casters
     (front and rear) with zero friction set by the simulator.  Matches config/service_robot.yaml. -->
<robot name="turtlebot_burger_like">
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.03"/>
      <mass value="1.0"/>
      <inertia ixx="0.004" ixy="0" ixz="0" iyy="0.004" iyz="0" izz="0.0055"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.06"/>
      <geometry><cylinder radius="0.105" length="0.14"/></geometry>
      <material name="dark"><color rgba="0.2 0.2 0.2 1"/></material>
    </visual>
    <collision>
      <origin xyz="0 0 0.06"/>
      <geometry><cylinder radius="0.105" length="0.14"/></geometry>
    </collision>
  </link>

  <link name="wheel_left_link">
    <inertial>
      <mass value="0.03"/>
      <inertia ixx="1e-5" ixy="0" ixz="0" iyy="1.7e-5" iyz="0" izz="1e-5"/>
    </inertial>
    <visual>
      <origin rpy="1.5707963 0 0"/>
      <geometry><cylinder radius="0.033" length="0.018"/></geometry>
    </visual>
    <collision>
      <origin rpy="1.5707963 0 0"/>
      <geometry><cylinder radius="0.033" length="0.018"/></geometry>
    </collision>
  </link>
  <joint name="wheel_left_joint" type="continuous">
    <parent link="base_link"/>
    <child link="wheel_left_link"/>
    <origin xyz="0 0.080 0"/>
    <axis xyz="0 1 0"/>
  </joint>

  <link name="wheel_right_link">
    <inertial>
      <mass value="0.03"/>
      <inertia ixx="1e-5" ixy="0" ixz="0" iyy="1.7e-5" iyz="0" izz="1e-5"/>
    </inertial>
    <visual>
      <origin rpy="1.5707963 0 0"/>
      <geometry><cylinder radius="0.033" length="0.018"/></geometry>
    </visual>
    <collision>
      <origin rpy="1.5707963 0 0"/>
      <geometry><cylinder radius="0.033" length="0.018"/></geometry>
    </collision>
  </link>
  <joint name="wheel_right_joint" type="continuous">
    <parent link="base_link"/>
    <child link="wheel_right_link"/>
    <origin xyz="0 -0.080 0"/>
    <axis xyz="0 1 0"/>
  </joint>

  <link name="caster_front_link">
    <inertial>
      <mass value="0.005"/>
      <inertia ixx="1e-7" ixy="0" ixz="0" iyy="1e-7" iyz="0" izz="1e-7"/>
    </inertial>
    <collision><geometry><sphere radius="0.015"/></geometry></collision>
  </link>
  <joint name="caster_front_joint" type="fixed">
    <parent link="base_link"/>
    <child link="caster_front_link"/>
    <origin xyz="0.075 0 -0.018"/>
  </joint>

  <link name="caster_back_link">
    <inertial>
      <mass value="0.005"/>
      <inertia ixx="1e-7" ixy="0" ixz="0" iyy="1e-7" iyz="0" izz="1e-7"/>
    </inertial>
    <collision><geometry><sphere radius="0.015"/></geometry></collision>
  </link>
  <joint name="caster_back_joint" type="fixed">
    <parent link="base_link"/>
    <child link="caster_back_link"/>
    <origin xyz="-0.075 0 -0.018"/>
  </joint>
</robot>

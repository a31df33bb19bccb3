<?xml version="1.0"?>
<!-- Planar Barrett WAM (WAM J2 shoulder pitch, J4 elbow), parameter set "true".
     Rendered by sim_backend/urdf.py; do not edit by hand. -->
<robot name="planar_wam">
  <link name="base">
    <inertial>
      <mass value="0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.1" rpy="0 0 0"/>
      <geometry><box size="0.18 0.18 0.2"/></geometry>
      <material name="base_grey"><color rgba="0.35 0.35 0.38 1"/></material>
    </visual>
  </link>
  <joint name="wam_j2" type="revolute">
    <parent link="base"/>
    <child link="upper_arm"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.2" upper="2.0" effort="60" velocity="10"/>
    <dynamics damping="0" friction="0"/>
  </joint>
  <link name="upper_arm">
    <inertial>
      <origin xyz="0.00052 0 0.11925" rpy="0 0 0"/>
      <mass value="5.6772"/>
      <inertia ixx="0.20474" ixy="0" ixz="0" iyy="0.20474" iyz="0" izz="0.020474000000000003"/>
    </inertial>
    <visual>
      <origin xyz="0.0225 0 0.275" rpy="0 0.0816363 0"/>
      <geometry><cylinder radius="0.045" length="0.551838"/></geometry>
      <material name="m0.8_0.8_0.82_1"><color rgba="0.8 0.8 0.82 1"/></material>
    </visual>
  </link>
  <joint name="wam_j4" type="revolute">
    <parent link="upper_arm"/>
    <child link="forearm"/>
    <origin xyz="0.045 0 0.55" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.9" upper="3.15" effort="30" velocity="10"/>
    <dynamics damping="0" friction="0"/>
  </joint>
  <link name="forearm">
    <inertial>
      <origin xyz="-0.03405 0 0.14054" rpy="0 0 0"/>
      <mass value="1.0651"/>
      <inertia ixx="0.018917" ixy="0" ixz="0" iyy="0.018917" iyz="0" izz="0.0018917"/>
    </inertial>
    <visual>
      <origin xyz="-0.0225 0 0.175" rpy="0 -0.12787 0"/>
      <geometry><cylinder radius="0.03" length="0.352881"/></geometry>
      <material name="m0.25_0.45_0.85_1"><color rgba="0.25 0.45 0.85 1"/></material>
    </visual>
    <collision>
      <origin xyz="-0.045 0 0.35" rpy="0 0 0"/>
      <geometry><sphere radius="0.01"/></geometry>
    </collision>
    <visual>
      <origin xyz="-0.045 0 0.35" rpy="0 0 0"/>
      <geometry><sphere radius="0.01"/></geometry>
      <material name="tool_orange"><color rgba="1.0 0.55 0.1 1"/></material>
    </visual>
  </link>
</robot>

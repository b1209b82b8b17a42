<?xml version='1.0' encoding='utf-8'?>
<robot name="planar3">
  <link name="base_link">
    <visual name="base">
      <geometry>
        <cylinder radius="0.15" length="0.04"/>
      </geometry>
      <origin xyz="0.0 0.0 -0.05" rpy="0.0 0.0 0.0"/>
      <material name="link_grey">
        <color rgba="0.65 0.67 0.72 1.0"/>
      </material>
    </visual>
  </link>
  <link name="link1">
    <inertial>
      <origin xyz="0.5 0.0 0.0" rpy="0.0 0.0 0.0"/>
      <mass value="1.0"/>
      <inertia ixx="0.0001" ixy="0.0" ixz="0.0" iyy="0.08333333333333333" iyz="0.0" izz="0.08333333333333333"/>
    </inertial>
    <visual name="joint1_marker">
      <geometry>
        <cylinder radius="0.08" length="0.06"/>
      </geometry>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 0.0 0.0"/>
      <material name="joint_orange">
        <color rgba="0.95 0.55 0.15 1.0"/>
      </material>
    </visual>
    <visual name="link1_body">
      <geometry>
        <cylinder radius="0.04" length="1.0"/>
      </geometry>
      <origin xyz="0.5 0.0 0.0" rpy="-0.0 1.5707963267948966 0.0"/>
      <material name="link_grey">
        <color rgba="0.65 0.67 0.72 1.0"/>
      </material>
    </visual>
  </link>
  <link name="link2">
    <inertial>
      <origin xyz="0.5 0.0 0.0" rpy="0.0 0.0 0.0"/>
      <mass value="1.0"/>
      <inertia ixx="0.0001" ixy="0.0" ixz="0.0" iyy="0.08333333333333333" iyz="0.0" izz="0.08333333333333333"/>
    </inertial>
    <visual name="joint2_marker">
      <geometry>
        <cylinder radius="0.08" length="0.06"/>
      </geometry>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 0.0 0.0"/>
      <material name="joint_orange">
        <color rgba="0.95 0.55 0.15 1.0"/>
      </material>
    </visual>
    <visual name="link2_body">
      <geometry>
        <cylinder radius="0.04" length="1.0"/>
      </geometry>
      <origin xyz="0.5 0.0 0.0" rpy="-0.0 1.5707963267948966 0.0"/>
      <material name="link_grey">
        <color rgba="0.65 0.67 0.72 1.0"/>
      </material>
    </visual>
  </link>
  <link name="link3">
    <inertial>
      <origin xyz="0.5 0.0 0.0" rpy="0.0 0.0 0.0"/>
      <mass value="1.0"/>
      <inertia ixx="0.0001" ixy="0.0" ixz="0.0" iyy="0.08333333333333333" iyz="0.0" izz="0.08333333333333333"/>
    </inertial>
    <visual name="joint3_marker">
      <geometry>
        <cylinder radius="0.08" length="0.06"/>
      </geometry>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 0.0 0.0"/>
      <material name="joint_orange">
        <color rgba="0.95 0.55 0.15 1.0"/>
      </material>
    </visual>
    <visual name="link3_body">
      <geometry>
        <cylinder radius="0.04" length="1.0"/>
      </geometry>
      <origin xyz="0.5 0.0 0.0" rpy="-0.0 1.5707963267948966 0.0"/>
      <material name="link_grey">
        <color rgba="0.65 0.67 0.72 1.0"/>
      </material>
    </visual>
  </link>
  <link name="end_effector">
    <visual name="tip">
      <geometry>
        <sphere radius="0.06"/>
      </geometry>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 0.0 0.0"/>
      <material name="tip_red">
        <color rgba="0.85 0.15 0.15 1.0"/>
      </material>
    </visual>
  </link>
  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0.0 0.0 0.0" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <limit effort="100.0" velocity="10.0" lower="-6.283185307179586" upper="6.283185307179586"/>
  </joint>
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="1.0 0.0 0.0" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <limit effort="100.0" velocity="10.0" lower="-6.283185307179586" upper="6.283185307179586"/>
  </joint>
  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="1.0 0.0 0.0" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <limit effort="100.0" velocity="10.0" lower="-6.283185307179586" upper="6.283185307179586"/>
  </joint>
  <joint name="end_effector_joint" type="fixed">
    <parent link="link3"/>
    <child link="end_effector"/>
    <origin xyz="1.0 0.0 0.0" rpy="0.0 0.0 0.0"/>
  </joint>
</robot>

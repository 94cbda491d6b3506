<?xml version="1.0"?>
<robot name="cartpole">
  <link name="world"/>
  <link name="cart">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.932112763669132"/>
      <inertia ixx="0.009693972742158972" ixy="0" ixz="0" iyy="0.032996791833887276" iyz="0" izz="0.038869102245002805"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry>
        <box size="0.6 0.3 0.2"/>
      </geometry>
    </visual>
  </link>
  <link name="pole">
    <inertial>
      <origin xyz="0 0 0.2500237663462683" rpy="0 0 0"/>
      <mass value="0.12812923866465725"/>
      <inertia ixx="0.002673059241779888" ixy="0" ixz="0" iyy="0.002673059241779888" iyz="0" izz="0.000006406461933234854"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.2500237663462683" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.01" length="0.5000475326925365"/>
      </geometry>
    </visual>
  </link>
  <joint name="slider" type="prismatic">
    <origin xyz="0 0 1" rpy="0 0 0"/>
    <parent link="world"/>
    <child link="cart"/>
    <axis xyz="1 0 0"/>
    <limit lower="-100" upper="100" effort="20" velocity="100"/>
  </joint>
  <joint name="hinge" type="continuous">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="cart"/>
    <child link="pole"/>
    <axis xyz="0 1 0"/>
    <limit lower="0" upper="0" effort="0" velocity="100"/>
  </joint>
</robot>

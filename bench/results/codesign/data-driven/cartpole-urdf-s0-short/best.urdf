<?xml version="1.0"?>
<robot name="cartpole">
  <link name="world"/>
  <link name="cart">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1"/>
      <inertia ixx="0.0104" ixy="0" ixz="0" iyy="0.0354" iyz="0" izz="0.0417"/>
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
      <origin xyz="0 0 0.5" rpy="0 0 0"/>
      <mass value="0.1"/>
      <inertia ixx="0.008335800000000003" ixy="0" ixz="0" iyy="0.008335800000000003" iyz="0" izz="0.000005000000000001531"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.5" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.01" length="1"/>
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

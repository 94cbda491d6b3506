<?xml version="1.0"?>
<robot name="acrobot">
  <link name="world"/>
  <link name="link1">
    <inertial>
      <origin xyz="0 0 -0.5" rpy="0 0 0"/>
      <mass value="1"/>
      <inertia ixx="0.083333333333" ixy="0" ixz="0" iyy="0.083333333333" iyz="0" izz="0.0012500000000000011"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.5" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.05" length="1"/>
      </geometry>
    </visual>
  </link>
  <link name="link2">
    <inertial>
      <origin xyz="0 0 -0.5" rpy="0 0 0"/>
      <mass value="1"/>
      <inertia ixx="0.083333333333" ixy="0" ixz="0" iyy="0.083333333333" iyz="0" izz="0.0012500000000000011"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.5" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.05" length="1"/>
      </geometry>
    </visual>
  </link>
  <joint name="shoulder" type="continuous">
    <origin xyz="0 0 2.5" rpy="0 0 0"/>
    <parent link="world"/>
    <child link="link1"/>
    <axis xyz="0 1 0"/>
    <limit lower="0" upper="0" effort="0" velocity="100"/>
  </joint>
  <joint name="elbow" type="continuous">
    <origin xyz="0 0 -1" rpy="0 0 0"/>
    <parent link="link1"/>
    <child link="link2"/>
    <axis xyz="0 1 0"/>
    <limit lower="0" upper="0" effort="10" velocity="100"/>
  </joint>
</robot>

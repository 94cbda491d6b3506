<?xml version="1.0"?>
<!-- mpcfolio's acrobot (Spong 1995 parameters: m = 1 kg, l = 1 m, lc = 0.5 m, I = m l²/12):
     two uniform rods hanging from a fixed shoulder; only the elbow is actuated.
     q = 0 hangs straight down; the swing-up goal is shoulder = π, elbow = 0. -->
<robot name="acrobot">
  <link name="world"/>
  <link name="link1">
    <inertial>
      <origin xyz="0 0 -0.5" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.083333333333" ixy="0" ixz="0" iyy="0.083333333333" iyz="0" izz="0.00125"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.5" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="1.0"/></geometry>
    </visual>
  </link>
  <link name="link2">
    <inertial>
      <origin xyz="0 0 -0.5" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.083333333333" ixy="0" ixz="0" iyy="0.083333333333" iyz="0" izz="0.00125"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.5" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="1.0"/></geometry>
    </visual>
  </link>
  <joint name="shoulder" type="continuous">
    <parent link="world"/>
    <child link="link1"/>
    <origin xyz="0 0 2.5" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="0" velocity="100"/>
  </joint>
  <joint name="elbow" type="continuous">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 -1.0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="10" velocity="100"/>
  </joint>
</robot>

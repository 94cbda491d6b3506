<?xml version="1.0"?>
<!-- mpcfolio's cart-pole: a 1 kg cart on a rail along x pushed by a force, a 0.1 kg pole of
     length 1 m on a free hinge. pole = 0 is upright; the swing-up starts hanging (π). -->
<robot name="cartpole">
  <link name="world"/>
  <link name="cart">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.0104" ixy="0" ixz="0" iyy="0.0354" iyz="0" izz="0.0417"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.6 0.3 0.2"/></geometry>
    </visual>
  </link>
  <link name="pole">
    <inertial>
      <origin xyz="0 0 0.5" rpy="0 0 0"/>
      <mass value="0.1"/>
      <inertia ixx="0.0083358" ixy="0" ixz="0" iyy="0.0083358" iyz="0" izz="0.0000050"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.5" rpy="0 0 0"/>
      <geometry><cylinder radius="0.01" length="1.0"/></geometry>
    </visual>
  </link>
  <joint name="slider" type="prismatic">
    <parent link="world"/>
    <child link="cart"/>
    <origin xyz="0 0 1.0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-100" upper="100" effort="20" velocity="100"/>
  </joint>
  <joint name="hinge" type="continuous">
    <parent link="cart"/>
    <child link="pole"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="0" velocity="100"/>
  </joint>
</robot>

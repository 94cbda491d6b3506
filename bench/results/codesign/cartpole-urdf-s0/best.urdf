<?xml version="1.0"?>
<robot name="cartpole">
  <link name="world"/>
  <link name="cart">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.5015927924888193"/>
      <inertia ixx="0.00521656504188372" ixy="0" ixz="0" iyy="0.017756384854104204" iyz="0" izz="0.020916419446783765"/>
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
      <origin xyz="0 0 0.27061106680864977" rpy="0 0 0"/>
      <mass value="0.03670765767840685"/>
      <inertia ixx="0.0008969523074080979" ixy="0" ixz="0" iyy="0.0008969523074080979" iyz="0" izz="0.0000018353828839209748"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.27061106680864977" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.01" length="0.5412221336172995"/>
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

<!-- A planar two-link arm: replace this file with your own robot (MJCF, MuJoCo 2.2). Every
     actuator needs a ctrlrange with ctrllimited="true" (data generation samples within it). -->
<mujoco model="two-link-arm">
  <option timestep="0.01" gravity="0 0 -9.81"/>
  <default>
    <joint type="hinge" axis="0 1 0" damping="0.1"/>
    <geom type="capsule" size="0.04" density="500"/>
  </default>
  <worldbody>
    <body name="upper" pos="0 0 1">
      <joint name="shoulder"/>
      <geom name="upper" fromto="0 0 0 0 0 -0.4"/>
      <body name="lower" pos="0 0 -0.4">
        <joint name="elbow"/>
        <geom name="lower" fromto="0 0 0 0 0 -0.4"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="shoulder" joint="shoulder" ctrllimited="true" ctrlrange="-8 8"/>
    <motor name="elbow" joint="elbow" ctrllimited="true" ctrlrange="-4 4"/>
  </actuator>
</mujoco>

<mujoco model="m">
  <option gravity="0 0 -9.81"/>
  <worldbody>
    <body name="b"><geom name="g" type="capsule" size="0.1 0.5"/><joint name="j" type="hinge"/></body>
    <geom name="floor" type="plane" size="1 1 0.1"/>
  </worldbody>
</mujoco>

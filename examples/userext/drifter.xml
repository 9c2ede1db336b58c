<mujoco model="integrator">
  <!-- Single integrator z' = u: slide x and slide y, each driven by a velocity servo, so ctrl = [v_x, v_y].
       Servo time constant m/kv = 1/200 = 5 ms. The hull radius is set to r/2 by the simulator. -->
  <default>
    <default class="integrator">
      <joint type="slide" damping="0" armature="0"/>
      <geom type="sphere" size="0.05" margin="0" gap="0" contype="1" conaffinity="1" condim="1" rgba="0.2 0.4 0.9 1"/>
      <velocity kv="200"/>
    </default>
  </default>
  <worldbody>
    <body name="base" pos="0 0 0.05" childclass="integrator">
      <inertial pos="0 0 0" mass="1" diaginertia="0.001 0.001 0.001"/>
      <joint name="x" axis="1 0 0"/>
      <joint name="y" axis="0 1 0"/>
      <geom name="hull"/>
    </body>
  </worldbody>
  <actuator>
    <velocity name="vx" joint="x" class="integrator"/>
    <velocity name="vy" joint="y" class="integrator"/>
  </actuator>
</mujoco>

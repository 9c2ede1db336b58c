<mujoco model="unicycle">
  <!-- Unicycle: slide x, slide y, hinge yaw, each driven by a velocity servo. ctrl = [v_x, v_y, turn rate].
       mj_saferl drives it as a unicycle: a command (v, omega) becomes the servo targets (v cos th, v sin th, omega)
       at the current heading th before every physics step, so the velocity across the heading is servoed to
       0 (the no-slip wheel). World-frame joint servos keep MuJoCo's step O(N); a body-frame site transmission
       would make it O(N^2). Servo time constants: m/kv = 1/200 = 5 ms, Izz/kv_yaw = 0.001/0.2 = 5 ms.
       The hull radius is set to r/2 by the simulator. -->
  <default>
    <default class="unicycle">
      <joint damping="0" armature="0"/>
      <geom type="sphere" size="0.05" margin="0" gap="0" contype="1" conaffinity="1" condim="1" rgba="0.2 0.4 0.9 1"/>
      <velocity kv="200"/>
      <default class="marker">
        <geom type="box" size="0.02 0.006 0.006" pos="0.04 0 0.03" contype="0" conaffinity="0" group="1" rgba="0.1 0.1 0.1 1"/>
      </default>
    </default>
  </default>
  <worldbody>
    <body name="base" pos="0 0 0.05" childclass="unicycle">
      <inertial pos="0 0 0" mass="1" diaginertia="0.001 0.001 0.001"/>
      <joint name="x" type="slide" axis="1 0 0"/>
      <joint name="y" type="slide" axis="0 1 0"/>
      <joint name="yaw" type="hinge" axis="0 0 1"/>
      <geom name="hull"/>
      <geom name="nose" class="marker"/>
    </body>
  </worldbody>
  <actuator>
    <velocity name="vx" joint="x" class="unicycle"/>
    <velocity name="vy" joint="y" class="unicycle"/>
    <velocity name="turn" joint="yaw" kv="0.2" class="unicycle"/>
  </actuator>
</mujoco>

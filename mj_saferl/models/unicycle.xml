<mujoco model="unicycle">
  <!-- Unicycle: slide x, slide y, hinge yaw. ctrl = [forward speed, lateral speed (held at 0), turn rate].
       "forward" and "lateral" are velocity servos on the body-frame site (site transmission), so they act
       along the heading and across it; holding "lateral" at 0 is the no-slip wheel. Servo time constants:
       m/kv = 1/200 = 5 ms, Izz/kv_yaw = 0.001/0.2 = 5 ms. The hull radius is set to r/2 by the simulator. -->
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
      <site name="drive" pos="0 0 0" size="0.01"/>
    </body>
  </worldbody>
  <actuator>
    <velocity name="forward" site="drive" gear="1 0 0 0 0 0" class="unicycle"/>
    <velocity name="lateral" site="drive" gear="0 1 0 0 0 0" class="unicycle"/>
    <velocity name="turn" joint="yaw" kv="0.2" class="unicycle"/>
  </actuator>
</mujoco>

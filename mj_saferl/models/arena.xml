<mujoco model="arena">
  <!-- Shared world: no gravity (planar robots, no floor friction), stiff velocity servos need implicitfast. -->
  <compiler angle="radian"/>
  <option timestep="0.002" gravity="0 0 0" integrator="implicitfast"/>
  <visual>
    <global offwidth="1920" offheight="1080"/>
    <quality shadowsize="0"/>
    <headlight ambient="0.5 0.5 0.5" diffuse="0.5 0.5 0.5" specular="0 0 0"/>
  </visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.93 0.93 0.93" rgb2="0.88 0.88 0.88" width="512" height="512"/>
    <material name="floor" texture="grid" texrepeat="1 1" texuniform="true" reflectance="0"/>
  </asset>
  <worldbody>
    <!-- Visual only: the floor takes part in no contact. -->
    <geom name="floor" type="plane" size="8 8 0.1" material="floor" contype="0" conaffinity="0"/>
    <camera name="top" pos="0 0 20" xyaxes="1 0 0 0 1 0" projection="orthographic" fovy="12"/>
  </worldbody>
</mujoco>

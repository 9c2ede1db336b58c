<mujoco model="scene_unicycle">
  <!-- Ten unicycle robots in the shared arena, for MuJoCo's viewer: python -m mujoco.viewer --mjcf=scene_unicycle.xml
       (mj_saferl builds the same scene for any N, places the robots and sets the hull radius to r/2). -->
  <include file="arena.xml"/>
  <asset>
    <model name="unicycle" file="unicycle.xml"/>
  </asset>
  <worldbody>
    <replicate count="10" offset="0.5 0 0">
      <attach model="unicycle" body="base" prefix="robot"/>
    </replicate>
  </worldbody>
</mujoco>

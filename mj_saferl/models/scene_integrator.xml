<mujoco model="scene_integrator">
  <!-- Ten integrator robots in the shared arena, for MuJoCo's viewer: python -m mujoco.viewer --mjcf=scene_integrator.xml
       (mj_saferl builds the same scene for any N, places the robots and sets the hull radius to r/2). -->
  <include file="arena.xml"/>
  <asset>
    <model name="integrator" file="integrator.xml"/>
  </asset>
  <worldbody>
    <replicate count="10" offset="0.5 0 0">
      <attach model="integrator" body="base" prefix="robot"/>
    </replicate>
  </worldbody>
</mujoco>

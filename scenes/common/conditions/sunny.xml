<!--
  Condition 'sunny' (Mid-Air trajectories 0xxx): high sun (elevation about 55 deg, from the
  south-south-east; light travels north-west), warm-white light, blue sky, light aerial haze far away.
  Distances are fractions of the pinned 100 m extent (common/visual.xml): fog 300-2500 m.
-->
<mujoco>
  <visual>
    <headlight ambient="0.32 0.33 0.36" diffuse="0.15 0.15 0.15" specular="0 0 0"/>
    <map fogstart="3" fogend="25" haze="0.25"/>
    <rgba fog="0.72 0.80 0.90 1" haze="0.78 0.85 0.94 1"/>
  </visual>
  <asset>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.28 0.48 0.82" rgb2="0.82 0.88 0.95"
             width="256" height="1536"/>
  </asset>
  <worldbody>
    <light name="sun" directional="true" castshadow="true" pos="0 0 100" dir="0.47 0.33 -0.82"
           diffuse="0.85 0.82 0.74" specular="0.2 0.2 0.2"/>
  </worldbody>
</mujoco>

<!--
  Condition 'sunset' (Mid-Air trajectories 1xxx): sun about 8 deg above the western horizon,
  orange light casting long shadows, dim blue ambient, orange-to-violet sky, warm haze.
  Fog 200-1800 m (fractions of the pinned 100 m extent).
-->
<mujoco>
  <visual>
    <headlight ambient="0.20 0.18 0.22" diffuse="0.10 0.08 0.08" specular="0 0 0"/>
    <map fogstart="2" fogend="18" haze="0.4"/>
    <rgba fog="0.78 0.58 0.48 1" haze="0.95 0.62 0.38 1"/>
  </visual>
  <asset>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.20 0.22 0.45" rgb2="0.98 0.55 0.28"
             width="256" height="1536"/>
  </asset>
  <worldbody>
    <!-- west is +y in the z-up world (x north, y west) -->
    <light name="sun" directional="true" castshadow="true" pos="0 0 100" dir="0.05 -0.99 -0.14"
           diffuse="1.00 0.62 0.36" specular="0.3 0.2 0.1"/>
  </worldbody>
</mujoco>

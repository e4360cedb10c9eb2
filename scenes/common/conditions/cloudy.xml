<!--
  Condition 'cloudy' (Mid-Air trajectories 3xxx): overcast, soft light from high up, no shadows,
  grey sky, moderate haze. Fog 100-1000 m (fractions of the pinned 100 m extent).
-->
<mujoco>
  <visual>
    <headlight ambient="0.40 0.41 0.43" diffuse="0.18 0.18 0.18" specular="0 0 0"/>
    <map fogstart="1" fogend="10" haze="0.45"/>
    <rgba fog="0.66 0.68 0.71 1" haze="0.70 0.72 0.75 1"/>
  </visual>
  <asset>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.52 0.55 0.60" rgb2="0.74 0.76 0.79"
             width="256" height="1536"/>
  </asset>
  <worldbody>
    <light name="sun" directional="true" castshadow="false" pos="0 0 100" dir="-0.1 0.1 -0.99"
           diffuse="0.50 0.50 0.52" specular="0 0 0"/>
  </worldbody>
</mujoco>

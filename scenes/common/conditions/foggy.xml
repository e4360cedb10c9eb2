<!--
  Condition 'foggy' (Mid-Air trajectories 2xxx): dense ground fog, diffuse grey light, sky the
  colour of the fog. Fog starts 3 m from the camera and hides everything beyond about 120 m
  (fractions of the pinned 100 m extent). No shadows.
-->
<mujoco>
  <visual>
    <headlight ambient="0.45 0.46 0.48" diffuse="0.20 0.20 0.20" specular="0 0 0"/>
    <map fogstart="0.03" fogend="1.2" haze="0.6"/>
    <rgba fog="0.76 0.78 0.80 1" haze="0.78 0.80 0.82 1"/>
  </visual>
  <asset>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.74 0.76 0.79" rgb2="0.78 0.80 0.82"
             width="256" height="1536"/>
  </asset>
  <worldbody>
    <light name="sun" directional="true" castshadow="false" pos="0 0 100" dir="-0.3 0.2 -0.93"
           diffuse="0.40 0.40 0.42" specular="0 0 0"/>
  </worldbody>
</mujoco>

<!--
  Rendering frame shared by every scene (include first).

  The model extent is pinned to 100 m so that every extent-relative visual number is a fixed
  distance in metres whatever the scene's size: znear 0.001 = 0.1 m, zfar 30 = 3000 m, and the
  condition files' fogstart/fogend are hundreds of metres (fogstart 0.5 = 50 m).
  With a 24-bit depth buffer this near/far pair resolves about 1 cm at 100 m depth.
-->
<mujoco>
  <statistic extent="100" center="0 0 10"/>
  <visual>
    <map znear="0.001" zfar="30"/>
  </visual>
</mujoco>

<!--
  Season palette 'winter': snow cover, bare grey-brown deciduous crowns, frosted conifers, snow on roofs.
  Defines the ground, grass, ground_checker, bark, crown_0..2, conifer, rock and roof materials
  that every scene uses: rgba tints of the noise textures of ../materials.xml (MuJoCo multiplies
  texture and material colour), except ground_checker (ci_small), a builtin checker.
-->
<mujoco>
  <asset>
    <!-- ground texture tile: 25 m; grass (urban parks) tile: 15 m -->
    <material name="ground" texture="ground_noise" texuniform="true" texrepeat="0.04 0.04" rgba="1.00 1.00 1.00 1"/>
    <material name="grass" texture="ground_noise" texuniform="true" texrepeat="0.0667 0.0667" rgba="1.00 1.00 1.00 1"/>
    <texture name="ground_checker" type="2d" builtin="checker" width="512" height="512" rgb1="0.92 0.93 0.96" rgb2="0.40 0.42 0.48" mark="random" random="0.08" markrgb="0.41 0.42 0.43"/>
    <!-- ci_small ground: 4 m checker tile (2 m squares) -->
    <material name="ground_checker" texture="ground_checker" texuniform="true" texrepeat="0.25 0.25"/>
    <material name="bark" texture="bark_noise" rgba="0.36 0.31 0.28 1"/>
    <material name="crown_0" texture="foliage_noise" rgba="0.55 0.48 0.42 1"/>
    <material name="crown_1" texture="foliage_noise" rgba="0.64 0.57 0.50 1"/>
    <material name="crown_2" texture="foliage_noise" rgba="0.48 0.43 0.39 1"/>
    <material name="conifer" texture="foliage_noise" rgba="0.34 0.44 0.38 1"/>
    <material name="rock" texture="rock_noise" rgba="0.80 0.80 0.83 1"/>
    <material name="roof" rgba="0.93 0.94 0.96 1"/>
  </asset>
</mujoco>

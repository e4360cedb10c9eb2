<!--
  Season palette 'fall': brown-olive grass, orange, red and yellow foliage, conifers stay green.
  Defines the ground, grass, ground_checker, bark, crown_0..2, conifer, rock and roof materials
  that every scene uses: rgba tints of the noise textures of ../materials.xml (MuJoCo multiplies
  texture and material colour), except ground_checker (ci_small), a builtin checker.
-->
<mujoco>
  <asset>
    <!-- ground texture tile: 25 m; grass (urban parks) tile: 15 m -->
    <material name="ground" texture="ground_noise" texuniform="true" texrepeat="0.04 0.04" rgba="0.66 0.54 0.28 1"/>
    <material name="grass" texture="ground_noise" texuniform="true" texrepeat="0.0667 0.0667" rgba="0.62 0.58 0.30 1"/>
    <texture name="ground_checker" type="2d" builtin="checker" width="512" height="512" rgb1="0.48 0.36 0.16" rgb2="0.90 0.78 0.50" mark="random" random="0.08" markrgb="0.22 0.16 0.07"/>
    <!-- ci_small ground: 4 m checker tile (2 m squares) -->
    <material name="ground_checker" texture="ground_checker" texuniform="true" texrepeat="0.25 0.25"/>
    <material name="bark" texture="bark_noise" rgba="0.42 0.32 0.25 1"/>
    <material name="crown_0" texture="foliage_noise" rgba="1.00 0.56 0.14 1"/>
    <material name="crown_1" texture="foliage_noise" rgba="0.90 0.26 0.12 1"/>
    <material name="crown_2" texture="foliage_noise" rgba="1.00 0.84 0.26 1"/>
    <material name="conifer" texture="foliage_noise" rgba="0.18 0.36 0.16 1"/>
    <material name="rock" texture="rock_noise" rgba="0.68 0.65 0.61 1"/>
    <material name="roof" rgba="0.50 0.20 0.15 1"/>
  </asset>
</mujoco>

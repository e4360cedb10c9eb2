<!--
  Season palette 'spring': fresh green grass, young light-green leaves, one blossoming (pale pink) tree variant.
  Defines the ground, grass, ground_checker, bark, crown_0..2, conifer, rock and roof materials
  that every scene uses: rgba tints of the noise textures of ../materials.xml (MuJoCo multiplies
  texture and material colour), except ground_checker (ci_small), a builtin checker.
-->
<mujoco>
  <asset>
    <!-- ground texture tile: 25 m; grass (urban parks) tile: 15 m -->
    <material name="ground" texture="ground_noise" texuniform="true" texrepeat="0.04 0.04" rgba="0.50 0.72 0.34 1"/>
    <material name="grass" texture="ground_noise" texuniform="true" texrepeat="0.0667 0.0667" rgba="0.55 0.78 0.36 1"/>
    <texture name="ground_checker" type="2d" builtin="checker" width="512" height="512" rgb1="0.30 0.50 0.20" rgb2="0.86 0.84 0.66" mark="random" random="0.08" markrgb="0.14 0.23 0.09"/>
    <!-- ci_small ground: 4 m checker tile (2 m squares) -->
    <material name="ground_checker" texture="ground_checker" texuniform="true" texrepeat="0.25 0.25"/>
    <material name="bark" texture="bark_noise" rgba="0.50 0.40 0.32 1"/>
    <material name="crown_0" texture="foliage_noise" rgba="0.50 0.82 0.34 1"/>
    <material name="crown_1" texture="foliage_noise" rgba="0.66 0.88 0.40 1"/>
    <material name="crown_2" texture="foliage_noise" rgba="1.00 0.86 0.92 1"/>
    <material name="conifer" texture="foliage_noise" rgba="0.22 0.46 0.22 1"/>
    <material name="rock" texture="rock_noise" rgba="0.72 0.70 0.66 1"/>
    <material name="roof" rgba="0.55 0.22 0.16 1"/>
  </asset>
</mujoco>

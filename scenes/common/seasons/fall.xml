<!--
  Season palette 'fall': brown-olive grass, orange, red and yellow foliage, conifers stay green.
  Defines the ground, grass, ground_detail, bark, crown_0..2, conifer, rock and roof materials
  that every scene uses: rgba tints of the noise textures of ../materials.xml (MuJoCo multiplies
  texture and material colour).
-->
<mujoco>
  <asset>
    <!-- ground texture tile: 25 m; grass (urban parks) tile: 15 m -->
    <material name="ground" texture="ground_noise" texuniform="true" texrepeat="0.04 0.04" rgba="0.66 0.54 0.28 1"/>
    <material name="grass" texture="ground_noise" texuniform="true" texrepeat="0.0667 0.0667" rgba="0.62 0.58 0.30 1"/>
    <!-- ci_small ground: 8 m tile of the high-contrast detail texture -->
    <material name="ground_detail" texture="ground_detail" texuniform="true" texrepeat="0.125 0.125" rgba="0.86 0.72 0.46 1"/>
    <material name="bark" texture="bark_noise" rgba="0.42 0.32 0.25 1"/>
    <material name="crown_0" texture="foliage_noise" rgba="1.00 0.56 0.14 1"/>
    <material name="crown_1" texture="foliage_noise" rgba="0.90 0.26 0.12 1"/>
    <material name="crown_2" texture="foliage_noise" rgba="1.00 0.84 0.26 1"/>
    <material name="conifer" texture="foliage_noise" rgba="0.18 0.36 0.16 1"/>
    <material name="rock" texture="rock_noise" rgba="0.68 0.65 0.61 1"/>
    <material name="roof" rgba="0.50 0.20 0.15 1"/>
  </asset>
</mujoco>

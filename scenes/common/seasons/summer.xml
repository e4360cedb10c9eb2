<!--
  Season palette 'summer': saturated grass with dry earth patches, dark full foliage.
  Defines the ground, grass, ground_detail, bark, crown_0..2, conifer, rock and roof materials
  that every scene uses: rgba tints of the noise textures of ../materials.xml (MuJoCo multiplies
  texture and material colour).
-->
<mujoco>
  <asset>
    <!-- ground texture tile: 25 m; grass (urban parks) tile: 15 m -->
    <material name="ground" texture="ground_noise" texuniform="true" texrepeat="0.04 0.04" rgba="0.42 0.62 0.24 1"/>
    <material name="grass" texture="ground_noise" texuniform="true" texrepeat="0.0667 0.0667" rgba="0.40 0.64 0.24 1"/>
    <!-- ci_small ground: 8 m tile of the high-contrast detail texture -->
    <material name="ground_detail" texture="ground_detail" texuniform="true" texrepeat="0.125 0.125" rgba="0.66 0.80 0.46 1"/>
    <material name="bark" texture="bark_noise" rgba="0.46 0.36 0.28 1"/>
    <material name="crown_0" texture="foliage_noise" rgba="0.26 0.56 0.20 1"/>
    <material name="crown_1" texture="foliage_noise" rgba="0.36 0.62 0.24 1"/>
    <material name="crown_2" texture="foliage_noise" rgba="0.44 0.66 0.26 1"/>
    <material name="conifer" texture="foliage_noise" rgba="0.17 0.38 0.17 1"/>
    <material name="rock" texture="rock_noise" rgba="0.74 0.71 0.66 1"/>
    <material name="roof" rgba="0.52 0.20 0.15 1"/>
  </asset>
</mujoco>

<!--
  Season palette 'spring': fresh green grass, young light-green leaves, one blossoming (pale pink) tree variant.
  Defines the ground, grass, ground_detail, bark, crown_0..2, conifer, rock and roof materials
  that every scene uses: rgba tints of the noise textures of ../materials.xml (MuJoCo multiplies
  texture and material colour).
-->
<mujoco>
  <asset>
    <!-- ground texture tile: 25 m; grass (urban parks) tile: 15 m -->
    <material name="ground" texture="ground_noise" texuniform="true" texrepeat="0.04 0.04" rgba="0.50 0.72 0.34 1"/>
    <material name="grass" texture="ground_noise" texuniform="true" texrepeat="0.0667 0.0667" rgba="0.55 0.78 0.36 1"/>
    <!-- ci_small ground: 8 m tile of the high-contrast detail texture -->
    <material name="ground_detail" texture="ground_detail" texuniform="true" texrepeat="0.125 0.125" rgba="0.70 0.86 0.54 1"/>
    <material name="bark" texture="bark_noise" rgba="0.50 0.40 0.32 1"/>
    <material name="crown_0" texture="foliage_noise" rgba="0.50 0.82 0.34 1"/>
    <material name="crown_1" texture="foliage_noise" rgba="0.66 0.88 0.40 1"/>
    <material name="crown_2" texture="foliage_noise" rgba="1.00 0.86 0.92 1"/>
    <material name="conifer" texture="foliage_noise" rgba="0.22 0.46 0.22 1"/>
    <material name="rock" texture="rock_noise" rgba="0.72 0.70 0.66 1"/>
    <material name="roof" rgba="0.55 0.22 0.16 1"/>
  </asset>
</mujoco>

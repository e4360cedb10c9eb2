<!--
  Season palette 'winter': snow cover, bare grey-brown deciduous crowns, frosted conifers, snow on roofs.
  Defines the ground, grass, ground_detail, bark, crown_0..2, conifer, rock and roof materials
  that every scene uses: rgba tints of the noise textures of ../materials.xml (MuJoCo multiplies
  texture and material colour).
-->
<mujoco>
  <asset>
    <!-- ground texture tile: 25 m; grass (urban parks) tile: 15 m -->
    <material name="ground" texture="ground_noise" texuniform="true" texrepeat="0.04 0.04" rgba="1.00 1.00 1.00 1"/>
    <material name="grass" texture="ground_noise" texuniform="true" texrepeat="0.0667 0.0667" rgba="1.00 1.00 1.00 1"/>
    <!-- ci_small ground: 8 m tile of the high-contrast detail texture -->
    <material name="ground_detail" texture="ground_detail" texuniform="true" texrepeat="0.125 0.125" rgba="0.94 0.95 0.98 1"/>
    <material name="bark" texture="bark_noise" rgba="0.36 0.31 0.28 1"/>
    <material name="crown_0" texture="foliage_noise" rgba="0.55 0.48 0.42 1"/>
    <material name="crown_1" texture="foliage_noise" rgba="0.64 0.57 0.50 1"/>
    <material name="crown_2" texture="foliage_noise" rgba="0.48 0.43 0.39 1"/>
    <material name="conifer" texture="foliage_noise" rgba="0.34 0.44 0.38 1"/>
    <material name="rock" texture="rock_noise" rgba="0.80 0.80 0.83 1"/>
    <material name="roof" rgba="0.93 0.94 0.96 1"/>
  </asset>
</mujoco>

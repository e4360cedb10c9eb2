<!--
  Season-independent textures and materials: noise textures, building facades, roads, CI obstacles.
  Season files (seasons/*.xml) define the vegetation, rock and ground materials by tinting the
  noise textures declared here.
-->
<mujoco>
  <asset>
    <!-- Procedural PNGs (simvo/sim/textures.py, fixed seed), passed in as assets. Natural ones are
         near-grey patterns that the season materials tint; facades are final colours. -->
    <texture name="ground_noise" type="2d" file="textures/ground.png"/>
    <texture name="foliage_noise" type="cube" file="textures/foliage.png"/>
    <texture name="bark_noise" type="cube" file="textures/bark.png"/>
    <texture name="rock_noise" type="cube" file="textures/rock.png"/>
    <!-- ci_small's ground: high-contrast noise at every scale (tinted by the seasons' ground_detail) -->
    <texture name="ground_detail" type="2d" file="textures/ground_detail.png"/>

    <!-- Facades: one tile = 4 bays x 4 floors = 12 m x 14 m of wall (2D texture, texuniform:
         texrepeat is tiles per metre along the face). A roof slab covers each building's top. -->
    <texture name="facade_concrete" type="2d" file="textures/facade_concrete.png"/>
    <texture name="facade_brick" type="2d" file="textures/facade_brick.png"/>
    <texture name="facade_glass" type="2d" file="textures/facade_glass.png"/>
    <texture name="facade_plaster" type="2d" file="textures/facade_plaster.png"/>
    <material name="facade_concrete" texture="facade_concrete" texuniform="true" texrepeat="0.08333 0.07143"/>
    <material name="facade_brick" texture="facade_brick" texuniform="true" texrepeat="0.08333 0.07143"/>
    <material name="facade_glass" texture="facade_glass" texuniform="true" texrepeat="0.08333 0.07143" specular="0.6" shininess="0.6"/>
    <material name="facade_plaster" texture="facade_plaster" texuniform="true" texrepeat="0.08333 0.07143"/>
    <material name="roof_flat" texture="rock_noise" rgba="0.42 0.42 0.44 1"/>

    <!-- Roads: asphalt with random light dots, lane marks as a separate material. -->
    <texture name="asphalt" type="2d" builtin="flat" width="256" height="256"
             rgb1="0.20 0.20 0.21" mark="random" random="0.25" markrgb="0.42 0.42 0.42"/>
    <material name="asphalt" texture="asphalt" texuniform="true" texrepeat="0.25 0.25"/>
    <material name="lane_mark" rgba="0.92 0.90 0.80 1"/>
    <texture name="sidewalk" type="2d" builtin="checker" width="64" height="64"
             rgb1="0.62 0.61 0.58" rgb2="0.52 0.51 0.49" mark="edge" markrgb="0.35 0.35 0.35"/>
    <material name="sidewalk" texture="sidewalk" texuniform="true" texrepeat="1 1"/>

    <!-- CI obstacles: strong, distinct patterns for parallax and feature tracking. -->
    <texture name="ci_box_a" type="cube" builtin="checker" width="64" height="64"
             rgb1="0.85 0.15 0.10" rgb2="0.95 0.90 0.80" mark="random" random="0.05" markrgb="0.1 0.1 0.1"/>
    <texture name="ci_box_b" type="cube" builtin="checker" width="64" height="64"
             rgb1="0.10 0.25 0.80" rgb2="0.95 0.85 0.20" mark="random" random="0.05" markrgb="0.1 0.1 0.1"/>
    <texture name="ci_box_c" type="cube" builtin="checker" width="64" height="64"
             rgb1="0.10 0.55 0.30" rgb2="0.95 0.95 0.95" mark="cross" markrgb="0.1 0.1 0.1"/>
    <material name="ci_box_a" texture="ci_box_a" texuniform="true" texrepeat="1 1"/>
    <material name="ci_box_b" texture="ci_box_b" texuniform="true" texrepeat="1 1"/>
    <material name="ci_box_c" texture="ci_box_c" texuniform="true" texrepeat="1 1"/>
    <material name="ci_pillar" texture="ci_box_b" texuniform="true" texrepeat="2 2"/>

  </asset>
</mujoco>

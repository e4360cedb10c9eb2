<!--
  ci_small: the CI scene and default of `simvo generate`. A 400 x 400 m ground of high-contrast noise, a ring
  of sixteen trees at 24-27 m from the centre, textured boxes and pillars for parallax, a house
  and a wall. Static (no procedural part): the seed does not change it. See README.md.
  Frame: z-up world (x north, y west), metres. Geom classes from common/classes.xml.
-->
<mujoco>
  <worldbody>
    <!-- size z: the spacing of the grid MuJoCo draws the plane with (10 m; on the 60 m plane of before,
         1 m and 3 m grids drew images at most 2/255 apart and 1 m cost 13 % of a 64 px frame). 200 m
         half-size: ground up to the horizon for the high missions (README.md) -->
    <geom name="ground" class="ground" type="plane" pos="0 0 0" size="200 200 10" material="ground_detail"/>

    <!-- obstacles near the ci_small_short flight (clearance >= 4 m from its path) -->
    <geom name="box_a" class="obstacle" type="box" pos="-8 -2 1.25" size="1.5 1.5 1.25" material="ci_box_a"/>
    <geom name="box_b" class="obstacle" type="box" pos="2 1.5 2" size="1.2 1.2 2" material="ci_box_b" euler="0 0 0.4"/>
    <geom name="box_c" class="obstacle" type="box" pos="14 -8 1.5" size="1 2 1.5" material="ci_box_c"/>
    <geom name="box_d" class="obstacle" type="box" pos="-12 6 1" size="2 1 1" material="ci_box_a" euler="0 0 -0.3"/>
    <geom name="box_e" class="obstacle" type="box" pos="-2 -17 0.6" size="0.6 0.6 0.6" material="ci_box_c"/>
    <geom name="pillar_a" class="obstacle" type="cylinder" pos="3 -15 3" size="0.6 3" material="ci_pillar"/>
    <geom name="pillar_b" class="obstacle" type="cylinder" pos="16 8 2.5" size="0.5 2.5" material="ci_pillar"/>
    <geom name="ball_a" class="obstacle" type="sphere" pos="-16 12 1.2" size="1.2" material="ci_box_b"/>

    <!-- two trees inside the ring -->
    <geom name="tree_in_a_trunk" class="tree" type="cylinder" pos="-3 5 1.6" size="0.25 2.1" material="bark"/>
    <geom name="tree_in_a_crown" class="tree" type="ellipsoid" pos="-3 5 4.9" size="2 1.8 2.2" material="crown_1"/>
    <geom name="tree_in_b_trunk" class="tree" type="cylinder" pos="8 -16 1.8" size="0.22 2.3" material="bark"/>
    <geom name="tree_in_b_crown" class="tree" type="mesh" mesh="conifer_m" pos="8 -16 1.8" material="conifer"/>

    <!-- house in the south-east corner and a wall along the north edge -->
    <geom name="house_walls" class="building" type="box" pos="-19 -19 1.5" size="3 2.5 2" material="facade_brick" euler="0 0 0.6"/>
    <geom name="wall_north" class="building" type="box" pos="22 -2 2" size="0.3 9 2" material="facade_concrete"/>

    <!-- ring of trees: hides the ground's edge and gives far parallax -->
    <geom name="ring_tree_00_trunk" class="tree" type="cylinder" pos="24.32 2.99 1.800" size="0.22 2.300" material="bark"/>
    <geom name="ring_tree_00_crown" class="tree" type="mesh" pos="24.32 2.99 1.50" mesh="conifer_m" material="conifer"/>
    <geom name="ring_tree_01_trunk" class="tree" type="cylinder" pos="25.27 7.97 1.750" size="0.28 2.250" material="bark"/>
    <geom name="ring_tree_01_crown" class="tree" type="ellipsoid" pos="25.27 7.97 4.48" size="2.70 2.45 2.40" material="crown_1"/>
    <geom name="ring_tree_02_trunk" class="tree" type="cylinder" pos="16.71 17.92 2.450" size="0.22 2.950" material="bark"/>
    <geom name="ring_tree_02_crown" class="tree" type="mesh" pos="16.71 17.92 2.00" mesh="conifer_l" material="conifer"/>
    <geom name="ring_tree_03_trunk" class="tree" type="cylinder" pos="7.08 25.54 2.000" size="0.28 2.500" material="bark"/>
    <geom name="ring_tree_03_crown" class="tree" type="ellipsoid" pos="7.08 25.54 4.94" size="3.30 2.20 2.20" material="crown_0"/>
    <geom name="ring_tree_04_trunk" class="tree" type="cylinder" pos="2.14 24.41 2.000" size="0.22 2.500" material="bark"/>
    <geom name="ring_tree_04_crown" class="tree" type="mesh" pos="2.14 24.41 1.50" mesh="conifer_slim" material="conifer"/>
    <geom name="ring_tree_05_trunk" class="tree" type="cylinder" pos="-10.99 24.11 1.650" size="0.28 2.150" material="bark"/>
    <geom name="ring_tree_05_crown" class="tree" type="ellipsoid" pos="-10.99 24.11 4.32" size="2.70 2.70 2.60" material="crown_2"/>
    <geom name="ring_tree_06_trunk" class="tree" type="cylinder" pos="-19.31 15.08 1.950" size="0.22 2.450" material="bark"/>
    <geom name="ring_tree_06_crown" class="tree" type="mesh" pos="-19.31 15.08 2.00" mesh="conifer_wide" material="conifer"/>
    <geom name="ring_tree_07_trunk" class="tree" type="cylinder" pos="-23.51 12.24 1.900" size="0.28 2.400" material="bark"/>
    <geom name="ring_tree_07_crown" class="tree" type="ellipsoid" pos="-23.51 12.24 4.78" size="3.30 2.45 2.40" material="crown_1"/>
    <geom name="ring_tree_08_trunk" class="tree" type="cylinder" pos="-24.49 -0.86 1.400" size="0.22 1.900" material="bark"/>
    <geom name="ring_tree_08_crown" class="tree" type="mesh" pos="-24.49 -0.86 1.50" mesh="conifer_s" material="conifer"/>
    <geom name="ring_tree_09_trunk" class="tree" type="cylinder" pos="-23.06 -13.05 2.150" size="0.28 2.650" material="bark"/>
    <geom name="ring_tree_09_crown" class="tree" type="ellipsoid" pos="-23.06 -13.05 5.24" size="2.70 2.20 2.20" material="crown_0"/>
    <geom name="ring_tree_10_trunk" class="tree" type="cylinder" pos="-18.77 -15.75 2.950" size="0.22 3.450" material="bark"/>
    <geom name="ring_tree_10_crown" class="tree" type="mesh" pos="-18.77 -15.75 2.00" mesh="conifer_xl" material="conifer"/>
    <geom name="ring_tree_11_trunk" class="tree" type="cylinder" pos="-9.28 -24.82 1.800" size="0.28 2.300" material="bark"/>
    <geom name="ring_tree_11_crown" class="tree" type="ellipsoid" pos="-9.28 -24.82 4.62" size="3.30 2.70 2.60" material="crown_2"/>
    <geom name="ring_tree_12_trunk" class="tree" type="cylinder" pos="2.99 -24.32 1.800" size="0.22 2.300" material="bark"/>
    <geom name="ring_tree_12_crown" class="tree" type="mesh" pos="2.99 -24.32 1.50" mesh="conifer_m" material="conifer"/>
    <geom name="ring_tree_13_trunk" class="tree" type="cylinder" pos="7.97 -25.27 2.050" size="0.28 2.550" material="bark"/>
    <geom name="ring_tree_13_crown" class="tree" type="ellipsoid" pos="7.97 -25.27 5.08" size="2.70 2.45 2.40" material="crown_1"/>
    <geom name="ring_tree_14_trunk" class="tree" type="cylinder" pos="17.92 -16.71 2.450" size="0.22 2.950" material="bark"/>
    <geom name="ring_tree_14_crown" class="tree" type="mesh" pos="17.92 -16.71 2.00" mesh="conifer_l" material="conifer"/>
    <geom name="ring_tree_15_trunk" class="tree" type="cylinder" pos="25.54 -7.08 1.550" size="0.28 2.050" material="bark"/>
    <geom name="ring_tree_15_crown" class="tree" type="ellipsoid" pos="25.54 -7.08 4.04" size="3.30 2.20 2.20" material="crown_0"/>
  </worldbody>
</mujoco>

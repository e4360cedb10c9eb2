<!--
  outdoor: Mid-Air-like countryside (static part). The terrain, forest, rocks and houses are
  procedural (simvo/sim/procedural.py: build_outdoor, from the seed); the clearing around the
  spawn is flattened to z = 0, so these landmarks stand on it. See README.md.
-->
<mujoco>
  <worldbody>
    <!-- take-off pad and a mast 12 m north of it: near features for the first seconds -->
    <geom name="pad" class="obstacle" type="box" pos="0 0 0.05" size="2 2 0.1" material="ci_box_c"/>
    <geom name="mast" class="obstacle" type="cylinder" pos="12 0 3.5" size="0.15 4" material="ci_pillar"/>
    <geom name="mast_flag" class="obstacle" type="box" pos="12 0.6 7" size="0.02 0.5 0.3" material="ci_box_a"/>
  </worldbody>
</mujoco>

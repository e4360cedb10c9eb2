<!--
  urban: city blocks (static part). Ground, streets, sidewalks, buildings and parks are
  procedural (simvo/sim/procedural.py: build_urban, from the seed). See README.md.
-->
<mujoco>
  <worldbody>
    <!-- obelisk on the central intersection, under the spawn (6 m tall; spawn at 15 m) -->
    <geom name="obelisk" class="building" type="box" pos="0 0 3" size="0.8 0.8 3" material="facade_concrete"/>
  </worldbody>
</mujoco>

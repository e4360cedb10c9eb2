<!--
  Default classes of scene geoms: one per segmentation kind.

  geom user[0] is the class id of the table in simvo/sim/scene.py (CLASS_NAMES):
  0 sky (background, no geom), 1 ground, 2 road, 3 tree, 4 rock, 5 building, 6 obstacle, 7 drone.
  Scene geoms have contype 0 / conaffinity 1: they never collide with each other, and only the
  drone's collision geoms (contype 1 / conaffinity 0, see drone/drone.xml) touch them.
-->
<mujoco>
  <default>
    <default class="scene">
      <geom contype="0" conaffinity="1" condim="3" group="0"/>
      <default class="ground"><geom user="1"/></default>
      <default class="road"><geom user="2"/></default>
      <default class="tree"><geom user="3"/></default>
      <default class="rock"><geom user="4"/></default>
      <default class="building"><geom user="5"/></default>
      <default class="obstacle"><geom user="6"/></default>
    </default>
  </default>
</mujoco>

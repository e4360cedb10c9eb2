<!--
  Conifer crowns: one unit cone (base radius 1 m on z = 0, apex at z = 1 m, 12 sides), scaled
  into six variants (MuJoCo scales meshes per asset, not per geom). Without faces MuJoCo renders
  and collides with the convex hull of the vertices. Names: conifer_<size>, base radius and
  height in metres in the comment of each; <name>__lod1 and <name>__lod2 are
  its coarser levels of detail (6 and 4 sides) for the merged visual meshes far from the camera.
-->
<mujoco>
  <asset>
    <!-- base radius 1.4 m, height 4.5 m -->
    <mesh name="conifer_s" scale="1.4 1.4 4.5" vertex="0 0 1  1.0000 0.0000 0 0.8660 0.5000 0 0.5000 0.8660 0 0.0000 1.0000 0 -0.5000 0.8660 0 -0.8660 0.5000 0 -1.0000 0.0000 0 -0.8660 -0.5000 0 -0.5000 -0.8660 0 -0.0000 -1.0000 0 0.5000 -0.8660 0 0.8660 -0.5000 0"/>
    <!-- base radius 2.0 m, height 6.5 m -->
    <mesh name="conifer_m" scale="2.0 2.0 6.5" vertex="0 0 1  1.0000 0.0000 0 0.8660 0.5000 0 0.5000 0.8660 0 0.0000 1.0000 0 -0.5000 0.8660 0 -0.8660 0.5000 0 -1.0000 0.0000 0 -0.8660 -0.5000 0 -0.5000 -0.8660 0 -0.0000 -1.0000 0 0.5000 -0.8660 0 0.8660 -0.5000 0"/>
    <!-- base radius 2.7 m, height 8.5 m -->
    <mesh name="conifer_l" scale="2.7 2.7 8.5" vertex="0 0 1  1.0000 0.0000 0 0.8660 0.5000 0 0.5000 0.8660 0 0.0000 1.0000 0 -0.5000 0.8660 0 -0.8660 0.5000 0 -1.0000 0.0000 0 -0.8660 -0.5000 0 -0.5000 -0.8660 0 -0.0000 -1.0000 0 0.5000 -0.8660 0 0.8660 -0.5000 0"/>
    <!-- base radius 3.3 m, height 11.0 m -->
    <mesh name="conifer_xl" scale="3.3 3.3 11.0" vertex="0 0 1  1.0000 0.0000 0 0.8660 0.5000 0 0.5000 0.8660 0 0.0000 1.0000 0 -0.5000 0.8660 0 -0.8660 0.5000 0 -1.0000 0.0000 0 -0.8660 -0.5000 0 -0.5000 -0.8660 0 -0.0000 -1.0000 0 0.5000 -0.8660 0 0.8660 -0.5000 0"/>
    <!-- base radius 1.6 m, height 7.5 m -->
    <mesh name="conifer_slim" scale="1.6 1.6 7.5" vertex="0 0 1  1.0000 0.0000 0 0.8660 0.5000 0 0.5000 0.8660 0 0.0000 1.0000 0 -0.5000 0.8660 0 -0.8660 0.5000 0 -1.0000 0.0000 0 -0.8660 -0.5000 0 -0.5000 -0.8660 0 -0.0000 -1.0000 0 0.5000 -0.8660 0 0.8660 -0.5000 0"/>
    <!-- base radius 3.0 m, height 6.0 m -->
    <mesh name="conifer_wide" scale="3.0 3.0 6.0" vertex="0 0 1  1.0000 0.0000 0 0.8660 0.5000 0 0.5000 0.8660 0 0.0000 1.0000 0 -0.5000 0.8660 0 -0.8660 0.5000 0 -1.0000 0.0000 0 -0.8660 -0.5000 0 -0.5000 -0.8660 0 -0.0000 -1.0000 0 0.5000 -0.8660 0 0.8660 -0.5000 0"/>
    <!-- levels of detail (simvo.sim.batching): the same cones with 6 and 4 sides, drawn far away -->
    <mesh name="conifer_s__lod1" scale="1.4 1.4 4.5" vertex="0 0 1  1.0000 0.0000 0 0.5000 0.8660 0 -0.5000 0.8660 0 -1.0000 0.0000 0 -0.5000 -0.8660 0 0.5000 -0.8660 0"/>
    <mesh name="conifer_s__lod2" scale="1.4 1.4 4.5" vertex="0 0 1  1.0000 0.0000 0 0.0000 1.0000 0 -1.0000 0.0000 0 0.0000 -1.0000 0"/>
    <mesh name="conifer_m__lod1" scale="2.0 2.0 6.5" vertex="0 0 1  1.0000 0.0000 0 0.5000 0.8660 0 -0.5000 0.8660 0 -1.0000 0.0000 0 -0.5000 -0.8660 0 0.5000 -0.8660 0"/>
    <mesh name="conifer_m__lod2" scale="2.0 2.0 6.5" vertex="0 0 1  1.0000 0.0000 0 0.0000 1.0000 0 -1.0000 0.0000 0 0.0000 -1.0000 0"/>
    <mesh name="conifer_l__lod1" scale="2.7 2.7 8.5" vertex="0 0 1  1.0000 0.0000 0 0.5000 0.8660 0 -0.5000 0.8660 0 -1.0000 0.0000 0 -0.5000 -0.8660 0 0.5000 -0.8660 0"/>
    <mesh name="conifer_l__lod2" scale="2.7 2.7 8.5" vertex="0 0 1  1.0000 0.0000 0 0.0000 1.0000 0 -1.0000 0.0000 0 0.0000 -1.0000 0"/>
    <mesh name="conifer_xl__lod1" scale="3.3 3.3 11.0" vertex="0 0 1  1.0000 0.0000 0 0.5000 0.8660 0 -0.5000 0.8660 0 -1.0000 0.0000 0 -0.5000 -0.8660 0 0.5000 -0.8660 0"/>
    <mesh name="conifer_xl__lod2" scale="3.3 3.3 11.0" vertex="0 0 1  1.0000 0.0000 0 0.0000 1.0000 0 -1.0000 0.0000 0 0.0000 -1.0000 0"/>
    <mesh name="conifer_slim__lod1" scale="1.6 1.6 7.5" vertex="0 0 1  1.0000 0.0000 0 0.5000 0.8660 0 -0.5000 0.8660 0 -1.0000 0.0000 0 -0.5000 -0.8660 0 0.5000 -0.8660 0"/>
    <mesh name="conifer_slim__lod2" scale="1.6 1.6 7.5" vertex="0 0 1  1.0000 0.0000 0 0.0000 1.0000 0 -1.0000 0.0000 0 0.0000 -1.0000 0"/>
    <mesh name="conifer_wide__lod1" scale="3.0 3.0 6.0" vertex="0 0 1  1.0000 0.0000 0 0.5000 0.8660 0 -0.5000 0.8660 0 -1.0000 0.0000 0 -0.5000 -0.8660 0 0.5000 -0.8660 0"/>
    <mesh name="conifer_wide__lod2" scale="3.0 3.0 6.0" vertex="0 0 1  1.0000 0.0000 0 0.0000 1.0000 0 -1.0000 0.0000 0 0.0000 -1.0000 0"/>
  </asset>
</mujoco>

<!--
  Stand-alone scene for the quadrotor (Menagerie style): a floor, a light and the hover keyframe.
  View it with `python -m mujoco.viewer --mjcf scenes/drone/scene.xml`. The simvo scenes include
  drone.xml the same way and write their own hover keyframe at their spawn pose.
-->
<mujoco model="simvo_quadrotor_scene">
  <option timestep="0.002" density="1.225" viscosity="1.8e-5" integrator="implicitfast"/>
  <include file="drone.xml"/>
  <asset>
    <texture name="floor" type="2d" builtin="checker" width="256" height="256" rgb1="0.3 0.3 0.35" rgb2="0.6 0.6 0.65"/>
    <material name="floor" texture="floor" texrepeat="10 10"/>
  </asset>
  <worldbody>
    <light name="sun" directional="true" pos="0 0 10" dir="0.3 0.2 -1"/>
    <geom name="floor" type="plane" size="10 10 0.1" material="floor" user="1"/>
  </worldbody>
  <keyframe>
    <!-- hovering 1 m up, each rotor at m g / 4 = 1.325 * 9.81 / 4 = 3.2496 N -->
    <key name="hover" qpos="0 0 1 1 0 0 0" ctrl="3.249563 3.249563 3.249563 3.249563"/>
  </keyframe>
</mujoco>

<!--
  simvo quadrotor: 1.325 kg "X" quadrotor, four rotors at (+-0.14, +-0.18) m, 0-13 N each.
  Frames: body FLU (x forward, y left, z up) in MuJoCo's z-up world. See README.md for every
  number's source, the inertia computation and the rotor spin directions.

  Actuator order follows PX4's Quadrotor-X numbering:
    1 thrust_fr  front-right (+0.14, -0.18)  spins CCW seen from above -> reaction torque -z
    2 thrust_rl  rear-left   (-0.14, +0.18)  spins CCW                 -> reaction torque -z
    3 thrust_fl  front-left  (+0.14, +0.18)  spins CW                  -> reaction torque +z
    4 thrust_rr  rear-right  (-0.14, -0.18)  spins CW                  -> reaction torque +z
  Diagonally opposite rotors spin the same way, so a roll or pitch command (two rotors on one
  side up) has no net yaw torque. gear = [0 0 1 0 0 k]: force along the rotor site's z and
  reaction torque k = -+0.0201 N m per N about it.

  Cameras (MuJoCo cameras look along their -z with +y up):
    color_left  at the body origin, looking forward (+x), image right = body -y (right).
    color_right 1 m to the right of color_left (MuJoCo body -y; Mid-Air's body +y in FRD).
    color_down  at the body origin, looking down (-z), image top = forward.
  All 90 deg vertical field of view: with square images fx = fy = W/2.
  Geom groups: 2 visual, 3 collision; onboard renders hide both. geom user[0] = 7 (class drone).
-->
<mujoco model="simvo_quadrotor">
  <default>
    <default class="drone">
      <site group="5" rgba="0.9 0.9 0.1 1"/>
      <default class="drone_visual">
        <geom contype="0" conaffinity="0" group="2" user="7" mass="0"/>
      </default>
      <default class="drone_collision">
        <geom contype="1" conaffinity="0" group="3" user="7" mass="0" rgba="0.9 0.2 0.2 0.3"/>
      </default>
      <default class="rotor">
        <site type="cylinder" size="0.01 0.002"/>
      </default>
      <default class="camera">
        <camera fovy="90"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="drone_body" rgba="0.12 0.12 0.14 1"/>
    <material name="drone_arm" rgba="0.22 0.22 0.24 1"/>
    <material name="drone_motor" rgba="0.55 0.55 0.58 1"/>
    <material name="drone_front" rgba="0.95 0.35 0.10 1"/>
    <material name="prop_ccw" rgba="0.20 0.45 0.90 0.45"/>
    <material name="prop_cw" rgba="0.95 0.60 0.10 0.45"/>
  </asset>

  <worldbody>
    <body name="drone" pos="0 0 1" childclass="drone">
      <freejoint name="drone_root"/>
      <!-- 0.725 kg central box 0.18 x 0.12 x 0.06 m + four 0.15 kg motor/rotor point masses at
           (+-0.14, +-0.18, 0) m; see README.md for the sums. -->
      <inertial pos="0 0 0" mass="1.325" diaginertia="0.0205275 0.013935 0.0340275"/>
      <site name="imu" pos="0 0 0" size="0.01"/>

      <!-- visual -->
      <geom class="drone_visual" name="body_visual" type="box" size="0.09 0.06 0.03" material="drone_body"/>
      <geom class="drone_visual" name="nose_visual" type="box" pos="0.095 0 0.01" size="0.01 0.03 0.01" material="drone_front"/>
      <geom class="drone_visual" name="arm_fr_visual" type="capsule" size="0.012" fromto="0 0 0.01 0.14 -0.18 0.01" material="drone_arm"/>
      <geom class="drone_visual" name="arm_rl_visual" type="capsule" size="0.012" fromto="0 0 0.01 -0.14 0.18 0.01" material="drone_arm"/>
      <geom class="drone_visual" name="arm_fl_visual" type="capsule" size="0.012" fromto="0 0 0.01 0.14 0.18 0.01" material="drone_arm"/>
      <geom class="drone_visual" name="arm_rr_visual" type="capsule" size="0.012" fromto="0 0 0.01 -0.14 -0.18 0.01" material="drone_arm"/>
      <geom class="drone_visual" name="motor_fr_visual" type="cylinder" pos="0.14 -0.18 0.01" size="0.02 0.015" material="drone_motor"/>
      <geom class="drone_visual" name="motor_rl_visual" type="cylinder" pos="-0.14 0.18 0.01" size="0.02 0.015" material="drone_motor"/>
      <geom class="drone_visual" name="motor_fl_visual" type="cylinder" pos="0.14 0.18 0.01" size="0.02 0.015" material="drone_motor"/>
      <geom class="drone_visual" name="motor_rr_visual" type="cylinder" pos="-0.14 -0.18 0.01" size="0.02 0.015" material="drone_motor"/>
      <geom class="drone_visual" name="prop_fr_visual" type="cylinder" pos="0.14 -0.18 0.03" size="0.12 0.002" material="prop_ccw"/>
      <geom class="drone_visual" name="prop_rl_visual" type="cylinder" pos="-0.14 0.18 0.03" size="0.12 0.002" material="prop_ccw"/>
      <geom class="drone_visual" name="prop_fl_visual" type="cylinder" pos="0.14 0.18 0.03" size="0.12 0.002" material="prop_cw"/>
      <geom class="drone_visual" name="prop_rr_visual" type="cylinder" pos="-0.14 -0.18 0.03" size="0.12 0.002" material="prop_cw"/>

      <!-- collision: the frame box and the four rotor discs (0.12 m propeller radius) -->
      <geom class="drone_collision" name="body_collision" type="box" size="0.1 0.065 0.035"/>
      <geom class="drone_collision" name="rotor_fr_collision" type="cylinder" pos="0.14 -0.18 0.02" size="0.125 0.02"/>
      <geom class="drone_collision" name="rotor_rl_collision" type="cylinder" pos="-0.14 0.18 0.02" size="0.125 0.02"/>
      <geom class="drone_collision" name="rotor_fl_collision" type="cylinder" pos="0.14 0.18 0.02" size="0.125 0.02"/>
      <geom class="drone_collision" name="rotor_rr_collision" type="cylinder" pos="-0.14 -0.18 0.02" size="0.125 0.02"/>

      <!-- thrust application points: rotor hubs, axes aligned with the body -->
      <site class="rotor" name="rotor_fr" pos="0.14 -0.18 0.02"/>
      <site class="rotor" name="rotor_rl" pos="-0.14 0.18 0.02"/>
      <site class="rotor" name="rotor_fl" pos="0.14 0.18 0.02"/>
      <site class="rotor" name="rotor_rr" pos="-0.14 -0.18 0.02"/>

      <camera class="camera" name="color_left" pos="0 0 0" xyaxes="0 -1 0 0 0 1"/>
      <camera class="camera" name="color_right" pos="0 -1 0" xyaxes="0 -1 0 0 0 1"/>
      <camera class="camera" name="color_down" pos="0 0 0" xyaxes="0 -1 0 1 0 0"/>
    </body>
  </worldbody>

  <actuator>
    <motor class="drone" name="thrust_fr" site="rotor_fr" gear="0 0 1 0 0 -0.0201" ctrllimited="true" ctrlrange="0 13"/>
    <motor class="drone" name="thrust_rl" site="rotor_rl" gear="0 0 1 0 0 -0.0201" ctrllimited="true" ctrlrange="0 13"/>
    <motor class="drone" name="thrust_fl" site="rotor_fl" gear="0 0 1 0 0 0.0201" ctrllimited="true" ctrlrange="0 13"/>
    <motor class="drone" name="thrust_rr" site="rotor_rr" gear="0 0 1 0 0 0.0201" ctrllimited="true" ctrlrange="0 13"/>
  </actuator>

  <sensor>
    <!-- ideal IMU at the body origin, FLU axes: specific force (m/s^2) and angular rate (rad/s) -->
    <accelerometer name="imu_accelerometer" site="imu"/>
    <gyro name="imu_gyro" site="imu"/>
  </sensor>
</mujoco>

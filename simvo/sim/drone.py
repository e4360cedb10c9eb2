"""The quadrotor as the controller sees it: parameters read from the compiled model, the mixer,
and the rigid-body state.

The MJCF is ``scenes/drone/drone.xml`` (README there gives every number's source). Frames:
MuJoCo z-up world (x north, y west, z up), FLU body (x forward, y left, z up) with its origin at
the centre of mass and the IMU. Units: metres, seconds, kilograms, newtons, radians.

Motor order (PX4 Quadrotor-X numbering): ``thrust_fr``, ``thrust_rl``, ``thrust_fl``,
``thrust_rr``. Front-right and rear-left spin counter-clockwise seen from above (reaction torque
on the body -z), front-left and rear-right clockwise (+z): diagonally opposite rotors spin the
same way, so roll and pitch commands carry no yaw torque.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from simvo.errors import ConfigError

MASS_KG = 1.325
GRAVITY_MPS2 = 9.81
#: Thrust per rotor that balances gravity: m g / 4 = 3.2496 N (FACTS 5).
HOVER_THRUST_N = MASS_KG * GRAVITY_MPS2 / 4.0
MOTOR_NAMES = ("thrust_fr", "thrust_rl", "thrust_fl", "thrust_rr")
ROOT_JOINT = "drone_root"
BODY_NAME = "drone"


@dataclass(frozen=True)
class DroneModel:
    """Indices and physical parameters of the quadrotor inside a compiled MuJoCo model.

    Attributes:
        body_id, qpos_adr, qvel_adr: where the free joint lives (qpos[adr:adr+7] = position
            xyz, quaternion wxyz; qvel[adr:adr+6] = world linear velocity, body angular velocity).
        actuator_ids: (4,) actuator ids in :data:`MOTOR_NAMES` order.
        geom_ids, collision_geom_ids: the drone's geoms / those that can touch the scene.
        mass_kg: total mass; inertia_kgm2: (3,) principal inertia about the FLU body axes.
        gravity_mps2: magnitude of the model's gravity.
        rotor_xy_m: (4, 2) rotor hub positions in the body frame.
        yaw_torque_per_thrust_m: (4,) reaction torque about body z per newton of thrust.
        thrust_range_n: (4, 2) min and max thrust per rotor.
        mixer: (4, 4) ``[F, tau_x, tau_y, tau_z] = mixer @ thrusts`` (N, N m, body axes).
        mixer_inv: (4, 4) its inverse.
    """

    body_id: int
    qpos_adr: int
    qvel_adr: int
    actuator_ids: np.ndarray
    geom_ids: np.ndarray
    collision_geom_ids: np.ndarray
    mass_kg: float
    inertia_kgm2: np.ndarray
    gravity_mps2: float
    rotor_xy_m: np.ndarray
    yaw_torque_per_thrust_m: np.ndarray
    thrust_range_n: np.ndarray
    mixer: np.ndarray
    mixer_inv: np.ndarray

    @property
    def hover_thrust_n(self) -> float:
        """Per-rotor thrust that balances gravity in this model."""
        return self.mass_kg * self.gravity_mps2 / 4.0

    def thrusts_from_wrench(self, collective_n: float, torque_body_nm) -> np.ndarray:
        """Rotor thrusts (4,) N realising a collective thrust and body torque (3,) (mixer inverse).

        When a rotor would leave its range the yaw torque is given up first (it is the weakest
        axis and the least important for staying in the air), then thrusts are clipped.
        """
        wrench = np.concatenate([[float(collective_n)], np.asarray(torque_body_nm, float)])
        thrusts = self.mixer_inv @ wrench
        lo, hi = self.thrust_range_n[:, 0], self.thrust_range_n[:, 1]
        if np.any(thrusts < lo) or np.any(thrusts > hi):
            no_yaw = self.mixer_inv[:, :3] @ wrench[:3]
            yaw_part = thrusts - no_yaw
            # largest fraction of the yaw command that keeps every rotor in range
            scale = 1.0
            for f0, dy, a, b in zip(no_yaw, yaw_part, lo, hi):
                if dy > 1e-12:
                    scale = min(scale, max(0.0, (b - f0) / dy))
                elif dy < -1e-12:
                    scale = min(scale, max(0.0, (a - f0) / dy))
            thrusts = no_yaw + scale * yaw_part
        return np.clip(thrusts, lo, hi)


def _id(model: mujoco.MjModel, obj: mujoco.mjtObj, name: str) -> int:
    i = mujoco.mj_name2id(model, obj, name)
    if i < 0:
        raise ConfigError(f"model has no {obj.name[6:].lower()} named {name!r}; include scenes/drone/drone.xml")
    return i


def drone_from_model(model: mujoco.MjModel) -> DroneModel:
    """Read the quadrotor's indices and parameters from a compiled model that includes drone.xml."""
    body_id = _id(model, mujoco.mjtObj.mjOBJ_BODY, BODY_NAME)
    joint_id = _id(model, mujoco.mjtObj.mjOBJ_JOINT, ROOT_JOINT)
    if model.jnt_type[joint_id] != mujoco.mjtJoint.mjJNT_FREE:
        raise ConfigError(f"joint {ROOT_JOINT!r} must be a free joint")
    act = np.array([_id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, n) for n in MOTOR_NAMES])
    if not np.allclose(model.body_ipos[body_id], 0.0) or not np.allclose(np.abs(model.body_iquat[body_id]), [1, 0, 0, 0]):
        raise ConfigError("the drone's inertial frame must coincide with its body frame")
    rotor_xy = np.empty((4, 2))
    for k, a in enumerate(act):
        site = model.actuator_trnid[a, 0]
        if model.actuator_trntype[a] != mujoco.mjtTrn.mjTRN_SITE or model.site_bodyid[site] != body_id:
            raise ConfigError(f"actuator {MOTOR_NAMES[k]} must act on a site of the drone body")
        if not np.allclose(np.abs(model.site_quat[site]), [1, 0, 0, 0]):
            raise ConfigError(f"rotor site of {MOTOR_NAMES[k]} must be aligned with the body")
        rotor_xy[k] = model.site_pos[site, :2]
    gear = model.actuator_gear[act]
    if not np.allclose(gear[:, :5], [0, 0, 1, 0, 0]):
        raise ConfigError("rotor actuators must have gear [0 0 1 0 0 k] (thrust along the rotor axis)")
    yaw_k = gear[:, 5].copy()
    mixer = np.vstack([np.ones(4), rotor_xy[:, 1], -rotor_xy[:, 0], yaw_k])
    geoms = np.flatnonzero(model.geom_bodyid == body_id)
    collide = geoms[(model.geom_contype[geoms] != 0) | (model.geom_conaffinity[geoms] != 0)]
    return DroneModel(body_id=body_id, qpos_adr=int(model.jnt_qposadr[joint_id]),
                      qvel_adr=int(model.jnt_dofadr[joint_id]), actuator_ids=act, geom_ids=geoms,
                      collision_geom_ids=collide, mass_kg=float(model.body_subtreemass[body_id]),
                      inertia_kgm2=model.body_inertia[body_id].copy(),
                      gravity_mps2=float(np.linalg.norm(model.opt.gravity)), rotor_xy_m=rotor_xy,
                      yaw_torque_per_thrust_m=yaw_k, thrust_range_n=model.actuator_ctrlrange[act].copy(),
                      mixer=mixer, mixer_inv=np.linalg.inv(mixer))


@dataclass(frozen=True)
class DroneState:
    """Rigid-body state of the quadrotor.

    Attributes:
        position_xyz: (3,) body origin in the z-up world, m.
        quat_wxyz: (4,) body(FLU) -> world(z-up) rotation.
        velocity_xyz: (3,) world-frame linear velocity, m/s.
        angular_velocity_body_xyz: (3,) body-frame (FLU) angular velocity, rad/s.
    """

    position_xyz: np.ndarray
    quat_wxyz: np.ndarray
    velocity_xyz: np.ndarray
    angular_velocity_body_xyz: np.ndarray

    @classmethod
    def at_rest(cls, position_xyz, yaw_rad: float = 0.0) -> "DroneState":
        """Level and still at a position, heading ``yaw_rad`` (about z-up, 0 = north)."""
        return cls(np.asarray(position_xyz, float), np.array([np.cos(yaw_rad / 2), 0, 0, np.sin(yaw_rad / 2)]),
                   np.zeros(3), np.zeros(3))

    @property
    def rotation(self) -> np.ndarray:
        """(3, 3) body(FLU) -> world(z-up) rotation matrix."""
        w, x, y, z = self.quat_wxyz / np.sqrt(self.quat_wxyz @ self.quat_wxyz)
        return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                         [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                         [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])

    @classmethod
    def from_data(cls, drone: DroneModel, data: mujoco.MjData) -> "DroneState":
        """Copy the state out of ``data``."""
        q = data.qpos[drone.qpos_adr:drone.qpos_adr + 7]
        v = data.qvel[drone.qvel_adr:drone.qvel_adr + 6]
        return cls(q[:3].copy(), q[3:7].copy(), v[:3].copy(), v[3:6].copy())

    def write(self, drone: DroneModel, data: mujoco.MjData) -> None:
        """Write this state into ``data`` (qpos/qvel of the free joint); call mj_forward after."""
        quat = np.asarray(self.quat_wxyz, float)
        norm = np.linalg.norm(quat)
        values = np.concatenate([self.position_xyz, quat / norm, self.velocity_xyz, self.angular_velocity_body_xyz])
        if not np.all(np.isfinite(values)) or norm < 1e-9:
            raise ConfigError("drone state contains NaN/infinity or a zero quaternion")
        data.qpos[drone.qpos_adr:drone.qpos_adr + 3] = self.position_xyz
        data.qpos[drone.qpos_adr + 3:drone.qpos_adr + 7] = quat / norm
        data.qvel[drone.qvel_adr:drone.qvel_adr + 3] = self.velocity_xyz
        data.qvel[drone.qvel_adr + 3:drone.qvel_adr + 6] = self.angular_velocity_body_xyz

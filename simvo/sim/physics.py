"""Fly the quadrotor through a scene: :class:`DroneSim` (stepping) and :func:`simulate_flight`.

Each physics step is ``mj_step1`` (positions, velocities, collision detection), a check of the
new contacts (any contact of a drone geom with the scene is a crash), then ``mj_step2``
(actuation, accelerations, integration with ``implicitfast``). The controller runs every
``physics_rate_hz / control_rate_hz`` steps and holds its rotor thrusts in between.

Ground truth is recorded every ``physics_rate_hz / gt_rate_hz`` steps at the instant *before*
that step's integration, so that position, attitude, velocity and the MuJoCo acceleration
``qacc`` all belong to the same time:

* acceleration_xyz is ``qacc[0:3]`` of the free joint, the world-frame linear acceleration of
  the body origin that MuJoCo's forward dynamics computes at that instant (gravity, rotor thrusts,
  fluid drag); not a finite difference;
* velocity_xyz is ``qvel[0:3]`` (world frame); angular_velocity_body_xyz is ``qvel[3:6]`` (FLU).

Frames: MuJoCo z-up world (x north, y west, z up), FLU body; quaternions w, x, y, z body->world.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from simvo import geometry as geo
from simvo.errors import ConfigError, SimulationError
from simvo.flight.controller import E_Z, CascadedController, ControllerGains, attitude_from_acceleration
from simvo.sim.drone import DroneModel, DroneState, drone_from_model
from simvo.sim.flight_spec import FLIGHT_SPEC_TYPES, check_rates
from simvo.sim.planner import Reference, Setpoint, plan_reference
from simvo.sim.scene import CLASS_NAMES
from simvo.trajectory import Trajectory

#: The flight is declared lost when the drone is this far (m) from its reference.
MAX_TRACKING_ERROR_M = 10.0

@dataclass(frozen=True)
class Collision:
    """A contact of the drone with the scene."""

    time_s: float
    drone_geom: str
    scene_geom: str
    scene_class: str
    position_xyz: np.ndarray

    def message(self) -> str:
        p = self.position_xyz
        return (f"collision at t = {self.time_s:.3f} s: drone geom {self.drone_geom!r} hit {self.scene_class} "
                f"geom {self.scene_geom!r} at ({p[0]:.2f}, {p[1]:.2f}, {p[2]:.2f}) m")


def _geom_name(model: mujoco.MjModel, geom_id: int) -> str:
    return mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, geom_id) or f"geom #{geom_id}"


def start_state_from_setpoint(setpoint: Setpoint, gravity_mps2: float = 9.81) -> DroneState:
    """The state a flight starts in when none is given: on the reference, in the attitude its
    acceleration and yaw ask for, turning at its yaw rate."""
    R = attitude_from_acceleration(setpoint.acceleration_xyz, setpoint.yaw_rad, gravity_mps2)
    w_body = R.T @ (setpoint.yaw_rate_rad_s * E_Z)
    return DroneState(np.array(setpoint.position_xyz, float), geo.rotmat_to_quat(R),
                      np.array(setpoint.velocity_xyz, float), w_body)


class DroneSim:
    """Step the quadrotor of a compiled scene: physics only (the flight software is :mod:`simvo.flight`).

    The stepping API for closed-loop use (the Gymnasium env): :meth:`reset` to a state,
    :meth:`apply_thrusts` (the rotor commands, clipped to their range), then :meth:`step_physics`,
    or :meth:`step_thrusts` (one control period with given thrusts); :attr:`state`,
    :attr:`time_s`, :attr:`thrusts_n` and :attr:`collision` describe the result. ``model`` and
    ``data`` are public so a renderer can draw the same MjData.

    Args:
        model: a compiled scene (``SceneBundle.model``) or any model including scenes/drone/drone.xml.
            Its ``opt.timestep`` is set to ``1 / physics_rate_hz``.
        physics_rate_hz, control_rate_hz: rates (Hz); the control rate must divide the physics rate.
        raise_on_collision: raise :class:`SimulationError` at the first contact with the scene
            (default); otherwise record it in :attr:`collision` and keep simulating.
    """

    def __init__(self, model: mujoco.MjModel, *, physics_rate_hz: int = 500, control_rate_hz: int = 250,
                 raise_on_collision: bool = True):
        physics_hz, control_hz, _ = check_rates(physics_rate_hz, control_rate_hz, control_rate_hz,
                                                where="simulation rates")
        self.model = model
        self.model.opt.timestep = 1.0 / physics_hz
        self.data = mujoco.MjData(model)
        self.drone: DroneModel = drone_from_model(model)
        self.physics_rate_hz, self.control_rate_hz = physics_hz, control_hz
        self.steps_per_control = physics_hz // control_hz
        self.raise_on_collision = raise_on_collision
        self._is_drone_geom = np.zeros(model.ngeom, dtype=bool)
        self._is_drone_geom[self.drone.geom_ids] = True
        self._class_of_geom = np.rint(model.geom_user[:, 0]).astype(int) if model.nuser_geom else np.zeros(model.ngeom, int)
        self._step = 0
        self.collision: Collision | None = None
        self.reset()

    # ------------------------------------------------------------------ state
    @property
    def time_s(self) -> float:
        """Simulated time since :meth:`reset` (s)."""
        return self._step / self.physics_rate_hz

    @property
    def state(self) -> DroneState:
        """Current rigid-body state (a copy)."""
        return DroneState.from_data(self.drone, self.data)

    @property
    def thrusts_n(self) -> np.ndarray:
        """Rotor thrusts (4,) N being applied, MOTOR_NAMES order."""
        return self.data.ctrl[self.drone.actuator_ids].copy()

    def reset(self, state: DroneState | None = None) -> DroneState:
        """Reset time and MjData; start in ``state`` (default: the model's qpos0, at rest)
        with every rotor at hover thrust. Returns the state."""
        mujoco.mj_resetData(self.model, self.data)
        if state is not None:
            state.write(self.drone, self.data)
        self.data.ctrl[self.drone.actuator_ids] = self.drone.hover_thrust_n
        self._step = 0
        self.collision = None
        mujoco.mj_forward(self.model, self.data)
        return self.state

    # ------------------------------------------------------------------ stepping
    def apply_thrusts(self, thrusts_n) -> np.ndarray:
        """Command the rotors (4,) N, MOTOR_NAMES order, clipped to their range; returns what is applied."""
        t = np.asarray(thrusts_n, float)
        if t.shape != (4,) or not np.all(np.isfinite(t)):
            raise ConfigError(f"thrusts must be 4 finite numbers in newtons, got {thrusts_n!r}")
        rng = self.drone.thrust_range_n
        applied = np.clip(t, rng[:, 0], rng[:, 1])
        self.data.ctrl[self.drone.actuator_ids] = applied
        return applied

    def step_physics(self) -> None:
        """Advance one physics step with the current thrusts, checking contacts and warnings."""
        m, d = self.model, self.data
        mujoco.mj_step1(m, d)
        if d.ncon:
            self._check_contacts()
        mujoco.mj_step2(m, d)
        self._step += 1
        if d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number:
            raise SimulationError(f"physics diverged at t = {self.time_s:.3f} s (MuJoCo bad acceleration)")

    def step_thrusts(self, thrusts_n) -> DroneState:
        """One control period with given rotor thrusts (4,) N (clipped to the rotors' range)."""
        self.apply_thrusts(thrusts_n)
        for _ in range(self.steps_per_control):
            self.step_physics()
        return self.state

    def _check_contacts(self) -> None:
        d = self.data
        g1 = d.contact.geom1[:d.ncon]
        g2 = d.contact.geom2[:d.ncon]
        hit = self._is_drone_geom[g1] ^ self._is_drone_geom[g2]
        if not np.any(hit) or self.collision is not None:
            return
        k = int(np.flatnonzero(hit)[0])
        a, b = int(g1[k]), int(g2[k])
        drone_g, scene_g = (a, b) if self._is_drone_geom[a] else (b, a)
        cls = self._class_of_geom[scene_g]
        self.collision = Collision(time_s=self.time_s, drone_geom=_geom_name(self.model, drone_g),
                                   scene_geom=_geom_name(self.model, scene_g),
                                   scene_class=CLASS_NAMES[cls] if 0 <= cls < len(CLASS_NAMES) else "unknown",
                                   position_xyz=d.contact.pos[k].copy())
        if self.raise_on_collision:
            raise SimulationError(self.collision.message())


@dataclass(frozen=True)
class FlightRecord:
    """Ground truth of a simulated flight, sampled at ``rate_hz``. N samples, z-up world, FLU body.

    Attributes:
        name: the flight's name.
        rate_hz, physics_rate_hz, control_rate_hz: sampling and simulation rates (Hz).
        time_s: (N,) seconds from the start, ``i / rate_hz``.
        qpos, qvel: (N, nq), (N, nv) the full MuJoCo state (for rendering: set qpos, mj_kinematics).
        position_xyz: (N, 3) body origin (IMU) in the world, m.
        quat_wxyz: (N, 4) body(FLU) -> world(z-up) rotation.
        velocity_xyz: (N, 3) world-frame velocity, m/s (``qvel[0:3]``).
        acceleration_xyz: (N, 3) world-frame acceleration, m/s^2 (MuJoCo ``qacc[0:3]``, no gravity).
        angular_velocity_body_xyz: (N, 3) FLU body rates, rad/s (``qvel[3:6]``).
        motor_thrusts_n: (N, 4) rotor thrusts applied from that instant, MOTOR_NAMES order.
        reference_position_xyz: (N, 3) the reference's position at the same times.
        reference_yaw_rad: (N,) the reference's yaw.
        reference: the :class:`~simvo.sim.planner.Reference` flown.
    """

    name: str
    rate_hz: int
    physics_rate_hz: int
    control_rate_hz: int
    time_s: np.ndarray
    qpos: np.ndarray
    qvel: np.ndarray
    position_xyz: np.ndarray
    quat_wxyz: np.ndarray
    velocity_xyz: np.ndarray
    acceleration_xyz: np.ndarray
    angular_velocity_body_xyz: np.ndarray
    motor_thrusts_n: np.ndarray
    reference_position_xyz: np.ndarray
    reference_yaw_rad: np.ndarray
    reference: Reference

    @property
    def angular_velocity_world_xyz(self) -> np.ndarray:
        """(N, 3) angular velocity in world axes, rad/s (R @ w_body)."""
        return geo.quat_rotate(self.quat_wxyz, self.angular_velocity_body_xyz)

    def trajectory(self) -> Trajectory:
        """Body poses as a :class:`~simvo.trajectory.Trajectory` (z-up world, FLU body)."""
        return Trajectory(self.time_s, self.position_xyz, self.quat_wxyz)

    def position_error_m(self) -> np.ndarray:
        """(N,) distance between the drone and its reference, m."""
        return np.linalg.norm(self.position_xyz - self.reference_position_xyz, axis=1)

    def rms_position_error_m(self) -> float:
        """Root-mean-square tracking error over the flight, m."""
        return float(np.sqrt(np.mean(self.position_error_m() ** 2)))


def _reference_of(scene_or_model, spec_or_reference, seed: int) -> Reference:
    if isinstance(spec_or_reference, Reference):
        return spec_or_reference
    if isinstance(spec_or_reference, FLIGHT_SPEC_TYPES):
        scene = None if isinstance(scene_or_model, mujoco.MjModel) else scene_or_model
        return plan_reference(spec_or_reference, scene=scene, seed=seed)
    raise ConfigError(f"expected a flight spec or a Reference, got {type(spec_or_reference).__name__}")


def simulate_flight(model, spec_or_reference, *, physics_rate_hz: int | None = None,
                    control_rate_hz: int | None = None, gt_rate_hz: int | None = None, seed: int,
                    start_state: DroneState | None = None, gains: ControllerGains | None = None) -> FlightRecord:
    """Fly a spec (or an already planned reference) in a scene and record the ground truth.

    Args:
        model: a ``SceneBundle`` (needed for random flights and ``agl`` altitudes) or its ``MjModel``.
        spec_or_reference: a flight spec (``WaypointFlight``, ``RandomExploreFlight``, ``MotionFlight``) or a
            planned ``Reference``.
        physics_rate_hz, control_rate_hz, gt_rate_hz: rates in Hz; default to the spec's ``rates``
            (500, 250, 100 for a ``Reference`` or a spec without rates). Must divide (ConfigError).
        seed: seed of the random flight generator (all randomness of the flight flows from it;
            the physics itself is deterministic).
        start_state: initial state; default: on the reference at t = 0, in the attitude its
            acceleration and yaw ask for.
        gains: controller gains (default :class:`ControllerGains`).

    Returns:
        The :class:`FlightRecord`, ``floor(duration * gt_rate_hz) + 1`` samples from t = 0.

    Raises:
        ConfigError: rates that do not divide, a spec that cannot be planned.
        SimulationError: the drone touched the scene (time, geom names), diverged, or lost its
            reference by more than :data:`MAX_TRACKING_ERROR_M`.
    """
    mj_model = model if isinstance(model, mujoco.MjModel) else model.model
    rates = getattr(spec_or_reference, "rates", None)
    physics_hz = physics_rate_hz if physics_rate_hz is not None else (rates.physics_hz if rates else 500)
    control_hz = control_rate_hz if control_rate_hz is not None else (rates.control_hz if rates else 250)
    gt_hz = gt_rate_hz if gt_rate_hz is not None else (rates.groundtruth_hz if rates else 100)
    physics_hz, control_hz, gt_hz = check_rates(physics_hz, control_hz, gt_hz, where="simulate_flight rates")
    reference = _reference_of(model, spec_or_reference, seed)

    sim = DroneSim(mj_model, physics_rate_hz=physics_hz, control_rate_hz=control_hz)
    # a planned flight's autopilot flies on the true state: the data-generation flights are not
    # closed-loop tests (the env's flight stack closes its loops on its own estimate)
    controller = CascadedController(sim.drone, control_hz, gains)
    first = reference.sample(0.0)
    sim.reset(start_state if start_state is not None else start_state_from_setpoint(first, sim.drone.gravity_mps2))
    steps_per_gt = physics_hz // gt_hz
    n_samples = int(np.floor(reference.duration_s * gt_hz + 1e-9)) + 1
    n_steps = (n_samples - 1) * steps_per_gt + 1
    nq, nv = mj_model.nq, mj_model.nv
    qpos = np.empty((n_samples, nq))
    qvel = np.empty((n_samples, nv))
    qacc = np.empty((n_samples, 3))
    thrust = np.empty((n_samples, 4))
    d, adr = sim.data, sim.drone.qvel_adr
    setpoints = reference.sample_many(np.arange(0, n_steps, sim.steps_per_control) / physics_hz)
    for k in range(n_steps):
        t = k / physics_hz
        if k % sim.steps_per_control == 0:
            setpoint = setpoints[k // sim.steps_per_control]
            sim.apply_thrusts(controller.compute(sim.state, setpoint))
            err = np.linalg.norm(d.qpos[sim.drone.qpos_adr:sim.drone.qpos_adr + 3] - setpoint.position_xyz)
            if err > MAX_TRACKING_ERROR_M:
                raise SimulationError(f"the drone lost its reference by {err:.1f} m at t = {t:.3f} s "
                                      f"(flight {reference.name!r})")
        if k % steps_per_gt == 0:
            i = k // steps_per_gt
            qpos[i], qvel[i] = d.qpos, d.qvel
            thrust[i] = d.ctrl[sim.drone.actuator_ids]
        sim.step_physics()
        if k % steps_per_gt == 0:
            qacc[i] = d.qacc[adr:adr + 3]  # computed by this step for the pre-step state

    times = np.arange(n_samples) / gt_hz
    pa = sim.drone.qpos_adr
    ref_pos = reference.positions(times)
    return FlightRecord(name=reference.name, rate_hz=gt_hz, physics_rate_hz=physics_hz, control_rate_hz=control_hz,
                        time_s=times, qpos=qpos, qvel=qvel, position_xyz=qpos[:, pa:pa + 3].copy(),
                        quat_wxyz=geo.quat_normalize(qpos[:, pa + 3:pa + 7]), velocity_xyz=qvel[:, adr:adr + 3].copy(),
                        acceleration_xyz=qacc, angular_velocity_body_xyz=qvel[:, adr + 3:adr + 6].copy(),
                        motor_thrusts_n=thrust, reference_position_xyz=ref_pos,
                        reference_yaw_rad=reference.yaws(times), reference=reference)


def new_data(model: mujoco.MjModel) -> mujoco.MjData:
    """A fresh ``MjData`` of ``model`` (for replaying recorded states, e.g. to render them)."""
    return mujoco.MjData(model)


def pose_recorded_state(model: mujoco.MjModel, data: mujoco.MjData, qpos: np.ndarray) -> None:
    """Put ``data`` in the recorded configuration ``qpos`` at rest and run forward kinematics, so a
    renderer draws the scene as it was at that instant (velocities play no part in a render)."""
    data.qpos[:] = qpos
    data.qvel[:] = 0.0
    mujoco.mj_forward(model, data)

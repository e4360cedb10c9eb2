"""The cascaded controller flying the physics model, simulate_flight's record, DroneSim stepping,
collision detection and rate checks."""

from __future__ import annotations

import numpy as np
import pytest

from simvo import geometry as geo
from simvo.errors import ConfigError, SimulationError
from simvo.sim.drone import DroneState
from simvo.sim.flight_spec import load_flight_spec, parse_flight_spec
from simvo.sim.physics import DroneSim, simulate_flight
from simvo.sim.planner import Setpoint, plan_reference
from simvo.sim.scene import build_scene

#: Tracking bound on ci_small_short (measured 0.010 m RMS, 0.019 m max at 500/250 Hz).
RMS_BOUND_M = 0.05
MAX_BOUND_M = 0.10


@pytest.fixture(scope="module")
def ci():
    return build_scene("ci_small", render_size=(32, 32))


@pytest.fixture(scope="module")
def short_record(ci):
    return simulate_flight(ci, load_flight_spec("ci_small_short"), seed=0)


def yaw_of(quat_wxyz) -> np.ndarray:
    return geo.yaw_of(geo.quat_to_rotmat(quat_wxyz))


def test_controller_tracks_ci_small_short(short_record):
    rec = short_record
    assert rec.rms_position_error_m() < RMS_BOUND_M
    assert rec.position_error_m().max() < MAX_BOUND_M
    yaw_err = np.angle(np.exp(1j * (yaw_of(rec.quat_wxyz) - rec.reference_yaw_rad)))
    assert np.degrees(np.max(np.abs(yaw_err))) < 8.0
    # roll and pitch follow the acceleration: the body z axis is along a + g e_z
    z_body = geo.quat_to_rotmat(rec.quat_wxyz)[:, :, 2]
    f = rec.acceleration_xyz + [0.0, 0.0, 9.81]
    cos = np.einsum("ij,ij->i", z_body, f / np.linalg.norm(f, axis=1, keepdims=True))
    assert np.degrees(np.arccos(np.clip(cos, -1, 1))).max() < 3.0
    tilt = np.degrees(np.arccos(z_body[:, 2]))
    assert 10.0 < tilt.max() < 45.0  # it really manoeuvres
    assert np.all((rec.motor_thrusts_n > 0.0) & (rec.motor_thrusts_n < 13.0))  # never saturates


def test_flight_record_is_consistent(short_record):
    rec = short_record
    n = rec.time_s.size
    assert rec.rate_hz == 100 and np.allclose(np.diff(rec.time_s), 0.01)
    assert n == int(np.floor(rec.reference.duration_s * 100 + 1e-9)) + 1
    for name in ("position_xyz", "velocity_xyz", "acceleration_xyz", "angular_velocity_body_xyz"):
        assert getattr(rec, name).shape == (n, 3)
    assert rec.quat_wxyz.shape == (n, 4) and rec.motor_thrusts_n.shape == (n, 4)
    np.testing.assert_allclose(np.linalg.norm(rec.quat_wxyz, axis=1), 1.0, atol=1e-12)
    np.testing.assert_array_equal(rec.position_xyz, rec.qpos[:, :3])
    # velocity is the derivative of position, acceleration (MuJoCo qacc) that of velocity
    dt = 0.01
    v_fd = (rec.position_xyz[2:] - rec.position_xyz[:-2]) / (2 * dt)
    np.testing.assert_allclose(v_fd, rec.velocity_xyz[1:-1], atol=0.01)
    a_fd = (rec.velocity_xyz[2:] - rec.velocity_xyz[:-2]) / (2 * dt)
    np.testing.assert_allclose(a_fd, rec.acceleration_xyz[1:-1], atol=0.1)
    # the body rates integrate to the attitude change: R_k^T R_{k+1} = exp(w dt) in the body
    R = geo.quat_to_rotmat(rec.quat_wxyz)
    w_fd = geo.so3_log(np.swapaxes(R[:-1], 1, 2) @ R[1:]) / dt
    mid = 0.5 * (rec.angular_velocity_body_xyz[:-1] + rec.angular_velocity_body_xyz[1:])
    np.testing.assert_allclose(w_fd, mid, atol=0.02)
    np.testing.assert_allclose(rec.angular_velocity_world_xyz, np.einsum("nij,nj->ni", R, rec.angular_velocity_body_xyz))
    traj = rec.trajectory()
    np.testing.assert_array_equal(traj.positions_xyz, rec.position_xyz)
    # starts on the reference at rest and ends near the last waypoint
    np.testing.assert_allclose(rec.position_xyz[0], [-14.0, -8.0, 2.0], atol=1e-4)
    assert np.linalg.norm(rec.position_xyz[-1] - [-4.0, 12.0, 3.0]) < 0.05


def test_simulation_is_deterministic(ci, short_record):
    again = simulate_flight(ci, load_flight_spec("ci_small_short"), seed=0)
    np.testing.assert_array_equal(again.qpos, short_record.qpos)
    np.testing.assert_array_equal(again.motor_thrusts_n, short_record.motor_thrusts_n)


def test_flying_into_a_box_raises_with_time_and_geom_names(ci):
    # straight at box_a (centre (-8, -2), 3 x 3 x 2.5 m) at 1.2 m height
    spec = parse_flight_spec({"name": "crash", "type": "waypoints", "waypoints": [
        {"position_m": [-14.0, -8.0, 1.2]}, {"position_m": [-4.0, 2.0, 1.2], "speed_mps": 3.0}]})
    with pytest.raises(SimulationError, match=r"collision at t = \d+\.\d+ s: drone geom '\w+_collision' hit "
                                              r"obstacle geom 'box_a'"):
        simulate_flight(ci, spec, seed=0)
    # flying into the ground is a collision too
    dive = parse_flight_spec({"name": "dive", "type": "waypoints", "waypoints": [
        {"position_m": [-14.0, -8.0, 2.0]}, {"position_m": [-12.0, -8.0, -1.0], "speed_mps": 2.0}]})
    with pytest.raises(SimulationError, match="ground geom 'ground'"):
        simulate_flight(ci, dive, seed=0)


def test_collisions_can_be_recorded_instead_of_raised(ci):
    sim = DroneSim(ci.model, raise_on_collision=False)
    sim.reset(DroneState.at_rest([-8.0 - 2.0, -2.0, 1.2]))  # 0.5 m from box_a's west face
    for _ in range(100):
        fly_to(sim, Setpoint.hover([-8.0, -2.0, 1.2]))
    assert sim.collision is not None and sim.collision.scene_geom == "box_a"
    assert sim.collision.scene_class == "obstacle" and 0.0 < sim.collision.time_s < 1.0


def test_rates_must_divide(ci):
    spec = load_flight_spec("ci_small_short")
    with pytest.raises(ConfigError, match="control rate 300 Hz does not divide"):
        simulate_flight(ci, spec, control_rate_hz=300, seed=0)
    with pytest.raises(ConfigError, match="ground-truth rate 70 Hz"):
        simulate_flight(ci, spec, gt_rate_hz=70, seed=0)
    with pytest.raises(ConfigError):
        DroneSim(ci.model, physics_rate_hz=500, control_rate_hz=0)


def test_other_rates_work(ci):
    spec = parse_flight_spec({"name": "hop", "type": "waypoints", "waypoints": [
        {"position_m": [-14.0, -8.0, 2.0]}, {"position_m": [-10.0, -8.0, 3.0], "speed_mps": 2.0}]})
    rec = simulate_flight(ci, spec, physics_rate_hz=1000, control_rate_hz=200, gt_rate_hz=200, seed=0)
    assert rec.rate_hz == 200 and np.allclose(np.diff(rec.time_s), 0.005)
    assert rec.rms_position_error_m() < RMS_BOUND_M
    assert ci.model.opt.timestep == pytest.approx(1e-3)


def test_drone_sim_holds_and_moves_to_setpoints(ci):
    sim = DroneSim(ci.model)
    start = DroneState.at_rest([-14.0, -8.0, 2.0], yaw_rad=0.3)
    sim.reset(start)
    assert sim.steps_per_control == 2 and sim.time_s == 0.0
    for _ in range(250):  # one second of hover
        state = fly_to(sim, Setpoint.hover([-14.0, -8.0, 2.0], 0.3))
    assert sim.time_s == pytest.approx(1.0)
    assert np.linalg.norm(state.position_xyz - start.position_xyz) < 0.005
    np.testing.assert_allclose(sim.thrusts_n, sim.drone.hover_thrust_n, atol=0.05)
    for _ in range(750):  # a 1 m step to the west and a 60 deg turn settle within 3 s
        state = fly_to(sim, Setpoint.hover([-14.0, -7.0, 2.0], 1.3))
    assert np.linalg.norm(state.position_xyz - [-14.0, -7.0, 2.0]) < 0.02
    assert abs(yaw_of(state.quat_wxyz) - 1.3) < 0.01
    # same inputs, same outputs
    other = DroneSim(ci.model)
    other.reset(start)
    for _ in range(50):
        a = fly_to(other, Setpoint.hover([-13.0, -8.0, 2.5]))
    sim.reset(start)
    sim._test_controller.reset()  # the controller's integral is the flight software's, not the simulator's
    for _ in range(50):
        b = fly_to(sim, Setpoint.hover([-13.0, -8.0, 2.5]))
    np.testing.assert_array_equal(a.position_xyz, b.position_xyz)


def test_open_loop_thrusts_and_free_fall(ci):
    sim = DroneSim(ci.model)
    sim.reset(DroneState.at_rest([0.0, 0.0, 15.0]))
    for _ in range(125):  # 0.5 s with the rotors off
        state = sim.step_thrusts(np.zeros(4))
    # air drag (MuJoCo's inertia-box fluid model, density 1.225) takes ~5 % off a 0.5 s drop
    assert -9.81 * 0.5 < state.velocity_xyz[2] < -0.9 * 9.81 * 0.5
    density, viscosity = ci.model.opt.density, ci.model.opt.viscosity
    try:
        ci.model.opt.density = ci.model.opt.viscosity = 0.0
        sim.reset(DroneState.at_rest([0.0, 0.0, 15.0]))
        for _ in range(125):
            state = sim.step_thrusts(np.zeros(4))
        assert state.velocity_xyz[2] == pytest.approx(-9.81 * 0.5, rel=1e-9)  # vacuum: exactly g t
    finally:
        ci.model.opt.density, ci.model.opt.viscosity = density, viscosity
    with pytest.raises(ConfigError):
        sim.step_thrusts([1.0, 2.0])


def test_random_flight_in_ci_small(ci):
    spec = parse_flight_spec({"name": "r", "type": "random", "duration_s": 12.0, "speed_mps": [2.0, 4.0],
                              "altitude_agl_m": [13.0, 16.0], "turn_rate_deg_s": [-40.0, 40.0],
                              "boundary_margin_m": 3.0})
    rec = simulate_flight(ci, spec, seed=5)
    assert rec.time_s[-1] == pytest.approx(12.0, abs=0.011)
    assert rec.rms_position_error_m() < RMS_BOUND_M
    assert np.all(ci.bounds.contains(rec.position_xyz))
    again = simulate_flight(ci, spec, seed=5)
    np.testing.assert_array_equal(again.position_xyz, rec.position_xyz)


def test_start_state_and_reference_inputs(ci):
    ref = plan_reference(load_flight_spec("ci_small_short"), scene=ci)
    offset = DroneState.at_rest([-14.0, -8.0, 2.3])
    rec = simulate_flight(ci.model, ref, seed=0, start_state=offset)  # a bare MjModel and a Reference
    assert rec.position_error_m()[0] == pytest.approx(0.3, abs=1e-6)
    assert rec.position_error_m()[-200:].max() < 0.05  # the controller pulls it back
    with pytest.raises(ConfigError, match="needs a scene"):
        simulate_flight(ci.model, load_flight_spec("random_explore"), seed=0)


def fly_to(sim, setpoint, controller=None):
    """One control period of the cascaded controller on the true state towards ``setpoint``."""
    from simvo.flight.controller import CascadedController

    if controller is None:
        controller = sim.__dict__.setdefault("_test_controller", CascadedController(sim.drone, sim.control_rate_hz))
    return sim.step_thrusts(controller.compute(sim.state, setpoint))

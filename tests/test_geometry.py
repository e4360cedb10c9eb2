"""Geometry against scipy and against itself on seeded random data."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from simvo import geometry as geo


def random_rotations(rng, n):
    return Rotation.random(n, random_state=np.random.RandomState(rng.integers(1 << 31))).as_matrix()


def test_quaternion_matrix_agrees_with_scipy(rng):
    q = rng.normal(size=(200, 4))
    R = geo.quat_to_rotmat(q)
    R_ref = Rotation.from_quat(q[:, [1, 2, 3, 0]]).as_matrix()
    np.testing.assert_allclose(R, R_ref, atol=1e-12)
    q_back = geo.rotmat_to_quat(R)
    q_ref = geo.quat_normalize(q)
    np.testing.assert_allclose(q_back, q_ref, atol=1e-12)


def test_rotmat_to_quat_stable_near_pi(rng):
    axes = rng.normal(size=(50, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    R = geo.so3_exp(axes * (np.pi - 1e-9))
    np.testing.assert_allclose(geo.quat_to_rotmat(geo.rotmat_to_quat(R)), R, atol=1e-12)


def test_quat_multiply_composes_rotations(rng):
    q1, q2 = geo.quat_normalize(rng.normal(size=(50, 4))), geo.quat_normalize(rng.normal(size=(50, 4)))
    np.testing.assert_allclose(geo.quat_to_rotmat(geo.quat_multiply(q1, q2)),
                               geo.quat_to_rotmat(q1) @ geo.quat_to_rotmat(q2), atol=1e-12)
    np.testing.assert_allclose(geo.quat_to_rotmat(geo.quat_multiply(q1, geo.quat_conjugate(q1))),
                               np.broadcast_to(np.eye(3), (50, 3, 3)), atol=1e-12)


def test_so3_exp_log_agree_with_scipy(rng):
    v = rng.normal(size=(200, 3))
    v *= rng.uniform(0, 3.1, size=(200, 1)) / np.linalg.norm(v, axis=1, keepdims=True)  # angles below pi
    v[:3] = [[0, 0, 0], [1e-10, 0, 0], [0, 2e-9, -1e-9]]
    R = geo.so3_exp(v)
    np.testing.assert_allclose(R, Rotation.from_rotvec(v).as_matrix(), atol=1e-12)
    np.testing.assert_allclose(geo.so3_log(R), v, atol=1e-9)
    np.testing.assert_allclose(geo.rotation_angle(R), np.linalg.norm(v, axis=1), atol=1e-7)


def test_euler_yxz_matches_scipy_intrinsic_YXZ(rng):
    a = np.column_stack([rng.uniform(-np.pi, np.pi, 300), rng.uniform(-np.pi / 2, np.pi / 2, 300),
                         rng.uniform(-np.pi, np.pi, 300)])
    R = geo.euler_yxz_to_rotmat(a)
    np.testing.assert_allclose(R, Rotation.from_euler("YXZ", a).as_matrix(), atol=1e-12)
    # R = Ry Rx Rz explicitly
    np.testing.assert_allclose(R[0], geo.rot_y(a[0, 0]) @ geo.rot_x(a[0, 1]) @ geo.rot_z(a[0, 2]), atol=1e-15)


def test_euler_roundtrip_identity(rng):
    a = np.column_stack([rng.uniform(-np.pi, np.pi, 500), rng.uniform(-np.pi / 2 + 1e-3, np.pi / 2 - 1e-3, 500),
                         rng.uniform(-np.pi, np.pi, 500)])
    np.testing.assert_allclose(geo.rotmat_to_euler_yxz(geo.euler_yxz_to_rotmat(a)), a, atol=1e-9)
    R = random_rotations(rng, 500)
    np.testing.assert_allclose(geo.euler_yxz_to_rotmat(geo.rotmat_to_euler_yxz(R)), R, atol=1e-12)


@pytest.mark.parametrize("theta_x", [np.pi / 2, -np.pi / 2])
def test_euler_gimbal_lock_reconstructs_rotation(theta_x, rng):
    for ty, tz in rng.uniform(-np.pi, np.pi, size=(20, 2)):
        R = geo.euler_yxz_to_rotmat([ty, theta_x, tz])
        a = geo.rotmat_to_euler_yxz(R)
        assert a[2] == 0.0 and abs(a[1] - theta_x) < 1e-6
        np.testing.assert_allclose(geo.euler_yxz_to_rotmat(a), R, atol=1e-9)


def test_small_angles_match_components():
    # for a small rotation the angles are the rotation-vector components in y, x, z order
    v = np.array([1e-4, -2e-4, 3e-4])  # x, y, z
    a = geo.rotmat_to_euler_yxz(geo.so3_exp(v))
    np.testing.assert_allclose(a, [v[1], v[0], v[2]], atol=1e-7)


def test_se3_inverse_relative_compose(rng):
    R = random_rotations(rng, 40)
    T = geo.se3_from_rt(R, rng.normal(size=(40, 3)) * 10)
    np.testing.assert_allclose(geo.se3_inverse(T) @ T, np.broadcast_to(np.eye(4), T.shape), atol=1e-12)
    rel = geo.relative_motions(T)
    np.testing.assert_allclose(T[:-1] @ rel, T[1:], atol=1e-12)
    # eq. 2 reproduces the absolute trajectory from the relative motions
    np.testing.assert_allclose(geo.compose_relative_motions(rel, T[0]), T, atol=1e-9)


def test_pose6_roundtrip(rng):
    T = geo.se3_from_rt(random_rotations(rng, 30), rng.normal(size=(30, 3)))
    np.testing.assert_allclose(geo.pose6_yxz_to_se3(geo.se3_to_pose6_yxz(T)), T, atol=1e-12)


def test_frame_changes_are_proper_rotations(rng):
    for M in (geo.R_NED_ZUP, geo.R_FRD_FLU, geo.R_BODY_CAM, geo.R_CV_GL):
        np.testing.assert_allclose(M @ M.T, np.eye(3), atol=1e-15)
        assert np.isclose(np.linalg.det(M), 1.0)
    R = random_rotations(rng, 10)
    p = rng.normal(size=(10, 3))
    R_ned, p_ned = geo.zup_flu_to_ned_frd(R, p)
    assert np.allclose(np.linalg.det(R_ned), 1.0)
    R_back, p_back = geo.ned_frd_to_zup_flu(R_ned, p_ned)
    np.testing.assert_allclose(R_back, R, atol=1e-12)
    np.testing.assert_allclose(p_back, p, atol=1e-12)
    # up in z-up is -z in NED; a forward-flying body with yaw 0 keeps x forward
    np.testing.assert_allclose(geo.zup_flu_to_ned_frd(np.eye(3), [0, 0, 5])[1], [0, 0, -5])
    # a body yawed +90 deg in z-up (turn left, to the west) is yawed -90 deg in NED
    R_ned_left, _ = geo.zup_flu_to_ned_frd(geo.rot_z(np.pi / 2), np.zeros(3))
    np.testing.assert_allclose(R_ned_left, geo.rot_z(-np.pi / 2), atol=1e-12)


def test_body_camera_axes():
    # camera z (optical axis) is body x (forward); camera x is body y (right); camera y is body z (down)
    np.testing.assert_array_equal(geo.R_BODY_CAM @ [0, 0, 1], [1, 0, 0])
    np.testing.assert_array_equal(geo.R_BODY_CAM @ [1, 0, 0], [0, 1, 0])
    np.testing.assert_array_equal(geo.R_BODY_CAM @ [0, 1, 0], [0, 0, 1])


def test_midair_to_kitti_forward_flight_moves_along_z():
    # body flies north (NED x) with yaw 0: in KITTI camera axes that is +z
    T = geo.se3_from_rt(np.broadcast_to(np.eye(3), (5, 3, 3)), np.column_stack([np.arange(5.0), np.zeros(5), np.zeros(5)]))
    P = geo.midair_to_kitti_poses(T)
    np.testing.assert_allclose(P[:, :3, 3], np.column_stack([np.zeros(5), np.zeros(5), np.arange(5.0)]), atol=1e-12)
    np.testing.assert_allclose(P[0], np.eye(4), atol=1e-15)


def test_intrinsics_from_fov_and_projection():
    K = geo.intrinsics_from_fov(1024, 1024, 90.0)
    np.testing.assert_allclose(K, [[512, 0, 512], [0, 512, 512], [0, 0, 1]], atol=1e-9)
    uv, z = geo.project_points(K, np.eye(4), np.array([[1.0, -1.0, 2.0]]))
    np.testing.assert_allclose(uv, [[768.0, 256.0]])
    assert z[0] == 2.0
    with pytest.raises(ValueError):
        geo.intrinsics_from_fov(0, 10, 90)


def test_roll_pitch_yaw_inverts_the_zyx_composition_and_yaw_is_vectorised():
    rng = np.random.default_rng(11)
    angles = np.column_stack([rng.uniform(-1.2, 1.2, 20), rng.uniform(-1.2, 1.2, 20), rng.uniform(-3.0, 3.0, 20)])
    Rs = np.array([geo.rot_z(y) @ geo.rot_y(p) @ geo.rot_x(r) for r, p, y in angles])
    for R, (r, p, y) in zip(Rs, angles):
        np.testing.assert_allclose(geo.roll_pitch_yaw(R), (r, p, y), atol=1e-12)
    np.testing.assert_allclose(geo.yaw_of(Rs), angles[:, 2], atol=1e-12)
    assert isinstance(geo.yaw_of(Rs[0]), float)


def test_rotmat_to_quat_of_one_matrix_equals_the_batch_path():
    """The plain-float path for a single matrix gives the batch path's quaternion (same branch, w >= 0),
    near every branch of Shepperd's method and at half turns."""
    from scipy.spatial.transform import Rotation

    Rs = np.concatenate([Rotation.random(500, random_state=1).as_matrix(), np.eye(3)[None],
                         geo.so3_exp(np.array([[np.pi, 0, 0], [0, np.pi - 1e-9, 0], [0, 0, -np.pi], [1e-12, 0, 0]]))])
    one = np.stack([geo.rotmat_to_quat(R) for R in Rs])
    np.testing.assert_allclose(one, geo.rotmat_to_quat(Rs), atol=1e-15)
    assert np.all(one[:, 0] >= 0.0)


def test_so3_exp_of_one_vector_equals_the_batch_path():
    rng = np.random.default_rng(0)
    V = np.concatenate([rng.normal(0.0, 1.0, (300, 3)), rng.normal(0.0, 1e-9, (5, 3)), np.zeros((1, 3)),
                        [[np.pi, 0.0, 0.0]]])
    np.testing.assert_allclose(np.stack([geo.so3_exp(v) for v in V]), geo.so3_exp(V), atol=1e-15)


def test_plain_float_cross_products_equal_numpys(rng):
    a, b = rng.normal(size=(50, 3)), rng.normal(size=(50, 3))
    np.testing.assert_allclose(geo.cross_rows(a, b), np.cross(a, b), rtol=0, atol=1e-15)
    np.testing.assert_allclose(geo.cross_rows(a, b[0]), np.cross(a, b[0]), rtol=0, atol=1e-15)
    for i in range(5):
        np.testing.assert_allclose(geo.cross3(a[i], b[i]), np.cross(a[i], b[i]), rtol=0, atol=1e-15)
    for d in (np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0]), a[0] / np.linalg.norm(a[0])):
        B = geo.normal_basis(d)
        np.testing.assert_allclose(B @ B.T, np.eye(2), atol=1e-12)
        np.testing.assert_allclose(B @ d, 0.0, atol=1e-12)


def test_single_quaternion_path_equals_the_batch_path(rng):
    q = rng.normal(size=(20, 4)) * 3.0  # not unit: both paths normalise
    batch = geo.quat_to_rotmat(q)
    for i in range(len(q)):  # the same operations in the same order: bit for bit
        np.testing.assert_array_equal(geo.quat_to_rotmat(q[i]), batch[i])


def test_so3_left_jacobian_maps_a_vector_increment_to_a_left_rotation_increment(rng):
    """``exp(v + dv) = exp(J_l(v) dv) exp(v)`` to first order, at large and at series-small angles."""
    for v in (rng.normal(0.0, 1.0, 3), np.array([3e-5, -1e-5, 2e-5])):
        J = geo.so3_left_jacobian(v)
        for k in range(3):
            h = 1e-6 * np.eye(3)[k]
            lhs = geo.so3_log(geo.so3_exp(v + h) @ geo.so3_exp(v).T) / 1e-6
            np.testing.assert_allclose(lhs, J[:, k], atol=1e-5)


def test_pixel_conventions_of_intrinsics():
    """simvo's K has pixel corners at integers (the centre of a 128 px image at 64); OpenCV's has pixel
    centres at integers (63.5); the two conversions invert each other and leave the focal length."""
    K = geo.intrinsics_from_fov(128, 96, 90.0)
    Kc = geo.intrinsics_to_pixel_centres(K)
    assert (Kc[0, 2], Kc[1, 2]) == (63.5, 47.5) and Kc[0, 0] == K[0, 0] == pytest.approx(48.0)
    np.testing.assert_array_equal(geo.intrinsics_to_pixel_corners(Kc), K)

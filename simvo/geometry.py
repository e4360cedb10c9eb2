"""Rigid-body geometry on numpy arrays: quaternions, SO(3)/SE(3), Euler angles, frame changes.

Conventions (see ``shared/docs/FACTS.md`` sections 1-4):

* Quaternions are ``(..., 4)`` arrays ordered **w, x, y, z**, Hamilton product, and rotate
  vectors from the body frame into the world frame (``v_world = R(q) v_body``).
* Rotation matrices are ``(..., 3, 3)``; homogeneous transforms are ``(..., 4, 4)`` and named
  ``T_a_b``: they map points in frame ``b`` into frame ``a`` (``p_a = T_a_b p_b``).
* Euler angles follow the paper: intrinsic Tait-Bryan y-x'-z'', ``R = Ry(theta_y) Rx(theta_x)
  Rz(theta_z)``, stored as ``[theta_y, theta_x, theta_z]`` in radians.
* Frames: MuJoCo world is z-up (x north, y west, z up) with an FLU body; Mid-Air is NED with an
  FRD body; cameras use x right, y down, z forward (OpenCV/KITTI).

This module imports numpy only, so that metrics and data code can use it without the
simulator or torch. It is written by hand rather than wrapping scipy's ``Rotation`` because it
must broadcast over arbitrary leading axes, keep float64 exactness for the 1e-9 trajectory
tests, and expose the paper's y-x'-z'' gimbal-lock convention explicitly; the tests check
every function against scipy.
"""

from __future__ import annotations

import numpy as np

# Below this |cos(theta_x)| the y-x'-z'' decomposition is treated as gimbal-locked.
GIMBAL_LOCK_EPS = 1e-9


def _as_float(a) -> np.ndarray:
    return np.asarray(a, dtype=np.float64)


# ----------------------------------------------------------------------------- quaternions


def quat_normalize(quat_wxyz) -> np.ndarray:
    """Return unit quaternions with a non-negative w (the canonical hemisphere). Shape (..., 4)."""
    q = _as_float(quat_wxyz)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., :1] < 0.0, -q, q)


def quat_multiply(q1_wxyz, q2_wxyz) -> np.ndarray:
    """Hamilton product ``q1 * q2`` (apply q2 first, then q1). Shapes broadcast, (..., 4)."""
    q1 = _as_float(q1_wxyz)
    q2 = _as_float(q2_wxyz)
    w1, x1, y1, z1 = np.moveaxis(q1, -1, 0)
    w2, x2, y2, z2 = np.moveaxis(q2, -1, 0)
    return np.stack(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ],
        axis=-1,
    )


def quat_conjugate(quat_wxyz) -> np.ndarray:
    """Conjugate (the inverse for unit quaternions). Shape (..., 4)."""
    q = _as_float(quat_wxyz).copy()
    q[..., 1:] *= -1.0
    return q


def quat_to_rotmat(quat_wxyz) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of quaternions (..., 4); the input need not be unit."""
    q = _as_float(quat_wxyz)
    if q.shape == (4,):  # one quaternion in plain floats (the flight stack reads its attitude per IMU sample)
        w, x, y, z = (q / np.linalg.norm(q)).tolist()
        return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                         [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                         [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = np.moveaxis(q, -1, 0)
    R = np.empty(q.shape[:-1] + (3, 3))
    R[..., 0, 0] = 1 - 2 * (y * y + z * z)
    R[..., 0, 1] = 2 * (x * y - w * z)
    R[..., 0, 2] = 2 * (x * z + w * y)
    R[..., 1, 0] = 2 * (x * y + w * z)
    R[..., 1, 1] = 1 - 2 * (x * x + z * z)
    R[..., 1, 2] = 2 * (y * z - w * x)
    R[..., 2, 0] = 2 * (x * z - w * y)
    R[..., 2, 1] = 2 * (y * z + w * x)
    R[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return R


def rotmat_to_quat(R) -> np.ndarray:
    """Unit quaternions (..., 4), w >= 0, of rotation matrices (..., 3, 3).

    Uses Shepperd's method: the largest of the four squared components is taken from the
    diagonal and the others from off-diagonal sums, which is stable for every rotation.
    """
    R = _as_float(R)
    if R.shape == (3, 3):
        return _rotmat_to_quat_one(R)
    m00, m11, m22 = R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]
    trace = m00 + m11 + m22
    # 4*w^2, 4*x^2, 4*y^2, 4*z^2 up to a common factor
    cand = np.stack([1 + trace, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22], -1)
    pick = np.argmax(cand, axis=-1)
    r21_m_r12 = R[..., 2, 1] - R[..., 1, 2]
    r02_m_r20 = R[..., 0, 2] - R[..., 2, 0]
    r10_m_r01 = R[..., 1, 0] - R[..., 0, 1]
    r10_p_r01 = R[..., 1, 0] + R[..., 0, 1]
    r02_p_r20 = R[..., 0, 2] + R[..., 2, 0]
    r21_p_r12 = R[..., 2, 1] + R[..., 1, 2]
    options = np.stack(
        [
            np.stack([cand[..., 0], r21_m_r12, r02_m_r20, r10_m_r01], -1),
            np.stack([r21_m_r12, cand[..., 1], r10_p_r01, r02_p_r20], -1),
            np.stack([r02_m_r20, r10_p_r01, cand[..., 2], r21_p_r12], -1),
            np.stack([r10_m_r01, r02_p_r20, r21_p_r12, cand[..., 3]], -1),
        ],
        -2,
    )
    q = np.take_along_axis(options, pick[..., None, None], axis=-2)[..., 0, :]
    return quat_normalize(q)


def _rotmat_to_quat_one(R: np.ndarray) -> np.ndarray:
    """:func:`rotmat_to_quat` of one (3, 3) matrix in plain floats (the same method and choice): the flight
    stack converts its attitude every control step, and the array version costs 0.17 ms a call."""
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = R.tolist()
    trace = m00 + m11 + m22
    cand = (1 + trace, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22)
    pick = max(range(4), key=cand.__getitem__)  # the first maximum, as np.argmax
    if pick == 0:
        q = (cand[0], m21 - m12, m02 - m20, m10 - m01)
    elif pick == 1:
        q = (m21 - m12, cand[1], m10 + m01, m02 + m20)
    elif pick == 2:
        q = (m02 - m20, m10 + m01, cand[2], m21 + m12)
    else:
        q = (m10 - m01, m02 + m20, m21 + m12, cand[3])
    n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]) ** 0.5
    s = -1.0 / n if q[0] / n < 0.0 else 1.0 / n
    return np.array([q[0] * s, q[1] * s, q[2] * s, q[3] * s])


def quat_rotate(quat_wxyz, vectors) -> np.ndarray:
    """Rotate vectors (..., 3) by quaternions (..., 4): ``R(q) v``."""
    return np.einsum("...ij,...j->...i", quat_to_rotmat(quat_wxyz), _as_float(vectors))


# ----------------------------------------------------------------------------- SO(3)


def cross3(a, b) -> np.ndarray:
    """Cross product (3,) of two 3-vectors in plain floats: np.cross's general axis handling costs
    30-100x more on single vectors, and the flight stack and the front end call it per IMU sample
    and per Gauss-Newton iteration."""
    a0, a1, a2 = float(a[0]), float(a[1]), float(a[2])
    b0, b1, b2 = float(b[0]), float(b[1]), float(b[2])
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def cross_rows(a, b) -> np.ndarray:
    """Row-wise cross products (n, 3) of (n, 3) arrays (either may be one (3,) vector): the numbers
    of np.cross without its axis handling."""
    a, b = _as_float(a), _as_float(b)
    ax, ay, az = a[..., 0], a[..., 1], a[..., 2]
    bx, by, bz = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx], axis=-1)


def normal_basis(d) -> np.ndarray:
    """(2, 3) orthonormal rows spanning the plane normal to the unit 3-vector ``d``."""
    a = (1.0, 0.0, 0.0) if abs(float(d[0])) < 0.9 else (0.0, 1.0, 0.0)
    e1 = cross3(d, a)
    e1 /= np.linalg.norm(e1)
    return np.stack([e1, cross3(d, e1)])


def skew(v) -> np.ndarray:
    """Skew-symmetric matrices (..., 3, 3) with ``skew(a) b = a x b``."""
    v = _as_float(v)
    S = np.zeros(v.shape[:-1] + (3, 3))
    S[..., 0, 1], S[..., 0, 2] = -v[..., 2], v[..., 1]
    S[..., 1, 0], S[..., 1, 2] = v[..., 2], -v[..., 0]
    S[..., 2, 0], S[..., 2, 1] = -v[..., 1], v[..., 0]
    return S


def so3_exp(rotvec) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of rotation vectors (..., 3) in radians (Rodrigues)."""
    v = _as_float(rotvec)
    if v.shape == (3,):  # one vector in plain floats (the solvers call this thousands of times a frame)
        x, y, z = v.tolist()
        t2 = x * x + y * y + z * z
        if t2 < 1e-16:
            a, b = 1.0 - t2 / 6.0, 0.5 - t2 / 24.0
        else:
            t = t2 ** 0.5
            a, b = np.sin(t) / t, (1.0 - np.cos(t)) / t2
        # I + a K + b K^2 with K = skew(v): K^2 = v v^T - |v|^2 I
        return np.array([[1.0 - b * (y * y + z * z), b * x * y - a * z, b * x * z + a * y],
                         [b * x * y + a * z, 1.0 - b * (x * x + z * z), b * y * z - a * x],
                         [b * x * z - a * y, b * y * z + a * x, 1.0 - b * (x * x + y * y)]])
    theta = np.linalg.norm(v, axis=-1)[..., None, None]
    K = skew(v)
    small = theta < 1e-8
    safe = np.where(small, 1.0, theta)
    a = np.where(small, 1.0 - theta**2 / 6.0, np.sin(safe) / safe)
    b = np.where(small, 0.5 - theta**2 / 24.0, (1.0 - np.cos(safe)) / safe**2)
    return np.eye(3) + a * K + b * (K @ K)


def so3_left_jacobian(rotvec) -> np.ndarray:
    """Left Jacobian (3, 3) of SO(3) at one rotation vector (3,) in radians:
    ``exp(v + dv) = exp(J_l(v) dv) exp(v)`` to first order,
    ``J_l = I + (1 - cos t) / t^2 [v]x + (t - sin t) / t^3 [v]x^2`` (series below 1e-4 rad)."""
    v = _as_float(rotvec)
    t2 = float(v @ v)
    if t2 < 1e-8:
        b, c = 0.5 - t2 / 24.0, 1.0 / 6.0 - t2 / 120.0
    else:
        t = t2 ** 0.5
        b, c = (1.0 - np.cos(t)) / t2, (t - np.sin(t)) / (t2 * t)
    K = skew(v)
    return np.eye(3) + b * K + c * (K @ K)


def so3_log(R) -> np.ndarray:
    """Rotation vectors (..., 3) in radians of rotation matrices (..., 3, 3); angle in [0, pi]."""
    q = rotmat_to_quat(R)  # w >= 0 so the angle is in [0, pi]
    w = np.clip(q[..., 0], -1.0, 1.0)
    xyz = q[..., 1:]
    s = np.linalg.norm(xyz, axis=-1)
    angle = 2.0 * np.arctan2(s, w)
    scale = np.where(s < 1e-12, 2.0, angle / np.where(s < 1e-12, 1.0, s))
    return xyz * scale[..., None]


def rotation_angle(R) -> np.ndarray:
    """Rotation angle in radians, in [0, pi], of rotation matrices (..., 3, 3)."""
    R = _as_float(R)
    c = (np.trace(R, axis1=-2, axis2=-1) - 1.0) / 2.0
    return np.arccos(np.clip(c, -1.0, 1.0))


def rot_x(angle_rad) -> np.ndarray:
    """Rotation about x by angle (...,) radians; (..., 3, 3)."""
    a = _as_float(angle_rad)
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([o, z, z], -1), np.stack([z, c, -s], -1), np.stack([z, s, c], -1)], -2)


def rot_y(angle_rad) -> np.ndarray:
    """Rotation about y by angle (...,) radians; (..., 3, 3)."""
    a = _as_float(angle_rad)
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([c, z, s], -1), np.stack([z, o, z], -1), np.stack([-s, z, c], -1)], -2)


def rot_z(angle_rad) -> np.ndarray:
    """Rotation about z by angle (...,) radians; (..., 3, 3)."""
    a = _as_float(angle_rad)
    c, s = np.cos(a), np.sin(a)
    if a.ndim == 0:  # one angle (the flight stack's heading, every control period): plain floats
        c, s = float(c), float(s)
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1), np.stack([z, z, o], -1)], -2)


def yaw_of(R) -> np.ndarray | float:
    """Heading of body->world rotations (..., 3, 3) in Z-Y-X (yaw-pitch-roll) order, radians:
    ``atan2(R[1, 0], R[0, 0])``. The same formula serves z-up/FLU and NED/FRD frames (about each
    world's own z axis: counter-clockwise from x in z-up, clockwise from north in NED)."""
    R = _as_float(R)
    yaw = np.arctan2(R[..., 1, 0], R[..., 0, 0])
    return float(yaw) if yaw.ndim == 0 else yaw


def roll_pitch_yaw(R) -> tuple[float, float, float]:
    """(roll, pitch, yaw) radians of one body->world rotation (3, 3), ``R = Rz(yaw) Ry(pitch) Rx(roll)``."""
    R = _as_float(R)
    return (float(np.arctan2(R[2, 1], R[2, 2])), float(-np.arcsin(np.clip(R[2, 0], -1.0, 1.0))), yaw_of(R))


def euler_yxz_to_rotmat(angles_yxz_rad) -> np.ndarray:
    """The paper's intrinsic y-x'-z'' angles [theta_y, theta_x, theta_z] (..., 3) -> R (..., 3, 3).

    ``R = Ry(theta_y) @ Rx(theta_x) @ Rz(theta_z)`` (scipy: ``from_euler("YXZ", ...)``).
    """
    a = _as_float(angles_yxz_rad)
    return rot_y(a[..., 0]) @ rot_x(a[..., 1]) @ rot_z(a[..., 2])


def rotmat_to_euler_yxz(R) -> np.ndarray:
    """Rotation matrices (..., 3, 3) -> intrinsic y-x'-z'' angles [theta_y, theta_x, theta_z].

    theta_x is in [-pi/2, pi/2], theta_y and theta_z in (-pi, pi]. With ``R = Ry Rx Rz``:
    ``R[1,2] = -sin(theta_x)``, ``R[0,2]/R[2,2] = tan(theta_y)``, ``R[1,0]/R[1,1] = tan(theta_z)``.
    At gimbal lock (cos(theta_x) ~ 0) only theta_y -/+ theta_z is defined; we then set
    theta_z = 0 and put the whole rotation about the vertical into theta_y, so that
    ``euler_yxz_to_rotmat(rotmat_to_euler_yxz(R)) == R`` still holds.
    """
    R = _as_float(R)
    sin_x = np.clip(-R[..., 1, 2], -1.0, 1.0)
    theta_x = np.arcsin(sin_x)
    cos_x = np.sqrt(R[..., 0, 2] ** 2 + R[..., 2, 2] ** 2)
    locked = cos_x < GIMBAL_LOCK_EPS
    theta_y = np.where(locked, np.arctan2(np.sign(sin_x) * R[..., 0, 1], R[..., 0, 0]),
                       np.arctan2(R[..., 0, 2], R[..., 2, 2]))
    theta_z = np.where(locked, 0.0, np.arctan2(R[..., 1, 0], R[..., 1, 1]))
    return np.stack([theta_y, theta_x, theta_z], axis=-1)


# ----------------------------------------------------------------------------- SE(3)


def se3_from_rt(R, t) -> np.ndarray:
    """Homogeneous transforms (..., 4, 4) from rotations (..., 3, 3) and translations (..., 3)."""
    R = _as_float(R)
    t = _as_float(t)
    shape = np.broadcast_shapes(R.shape[:-2], t.shape[:-1])
    T = np.zeros(shape + (4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = t
    T[..., 3, 3] = 1.0
    return T


def se3_from_quat_pos(quat_wxyz, position_xyz) -> np.ndarray:
    """Transforms (..., 4, 4) from body->world quaternions (..., 4) and positions (..., 3)."""
    return se3_from_rt(quat_to_rotmat(quat_wxyz), position_xyz)


def se3_inverse(T) -> np.ndarray:
    """Inverse of rigid transforms (..., 4, 4), computed as [R^T | -R^T t] (exact, no solve)."""
    T = _as_float(T)
    Rt = np.swapaxes(T[..., :3, :3], -1, -2)
    return se3_from_rt(Rt, -np.einsum("...ij,...j->...i", Rt, T[..., :3, 3]))


def se3_relative(T_w_a, T_w_b) -> np.ndarray:
    """Relative transform ``T_a_b = inv(T_w_a) @ T_w_b`` (motion from a to b, in a's frame)."""
    return se3_inverse(T_w_a) @ _as_float(T_w_b)


def se3_apply(T_a_b, points_b) -> np.ndarray:
    """Map points (..., 3) in frame b into frame a."""
    T = _as_float(T_a_b)
    return np.einsum("...ij,...j->...i", T[..., :3, :3], _as_float(points_b)) + T[..., :3, 3]


def relative_motions(T_w_i) -> np.ndarray:
    """Consecutive relative motions ``T_{i-1,i} = inv(P_{i-1}) P_i`` of a (N, 4, 4) stack -> (N-1, 4, 4)."""
    T = _as_float(T_w_i)
    return se3_relative(T[:-1], T[1:])


def compose_relative_motions(T_rel, T_w_0=None) -> np.ndarray:
    """Absolute poses by the paper's eq. 2, ``P_i = P_{i-1} T_{i-1,i}``.

    Args:
        T_rel: (N-1, 4, 4) consecutive relative motions, each in the frame of the earlier pose.
        T_w_0: (4, 4) first pose; identity by default.

    Returns:
        (N, 4, 4) absolute poses, ``P_0 = T_w_0``.
    """
    T_rel = _as_float(T_rel)
    out = np.empty((T_rel.shape[0] + 1, 4, 4))
    out[0] = np.eye(4) if T_w_0 is None else _as_float(T_w_0)
    for i in range(T_rel.shape[0]):
        out[i + 1] = out[i] @ T_rel[i]
    return out


def pose6_yxz_to_se3(pose6) -> np.ndarray:
    """The network target/output [theta_y, theta_x, theta_z, t_x, t_y, t_z] (..., 6) -> (..., 4, 4)."""
    p = _as_float(pose6)
    return se3_from_rt(euler_yxz_to_rotmat(p[..., :3]), p[..., 3:6])


def se3_to_pose6_yxz(T) -> np.ndarray:
    """Transforms (..., 4, 4) -> [theta_y, theta_x, theta_z, t_x, t_y, t_z] (..., 6)."""
    T = _as_float(T)
    return np.concatenate([rotmat_to_euler_yxz(T[..., :3, :3]), T[..., :3, 3]], axis=-1)


# ----------------------------------------------------------------------------- frames

#: NED world <- MuJoCo z-up world (x north, y west, z up): a 180 degree turn about x.
R_NED_ZUP = np.diag([1.0, -1.0, -1.0])
#: FRD body <- FLU body: the same 180 degree turn about x.
R_FRD_FLU = np.diag([1.0, -1.0, -1.0])
#: Body FRD <- camera (x right, y down, z forward): columns are the camera axes in the body.
R_BODY_CAM = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
#: OpenCV camera (x right, y down, z forward) <- MuJoCo/OpenGL camera (x right, y up, looks -z).
R_CV_GL = np.diag([1.0, -1.0, -1.0])


def zup_flu_to_ned_frd(R_zup_flu, p_zup) -> tuple[np.ndarray, np.ndarray]:
    """Change a body pose from MuJoCo's z-up world / FLU body to NED world / FRD body.

    Args:
        R_zup_flu: (..., 3, 3) body(FLU)->world(z-up) rotations.
        p_zup: (..., 3) positions in the z-up world, metres.

    Returns:
        ``(R_ned_frd, p_ned)`` with ``R_ned_frd = R_NED_ZUP R_zup_flu R_FRD_FLU^T``.
    """
    R = R_NED_ZUP @ _as_float(R_zup_flu) @ R_FRD_FLU.T
    return R, np.einsum("ij,...j->...i", R_NED_ZUP, _as_float(p_zup))


def ned_frd_to_zup_flu(R_ned_frd, p_ned) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of :func:`zup_flu_to_ned_frd`."""
    R = R_NED_ZUP.T @ _as_float(R_ned_frd) @ R_FRD_FLU
    return R, np.einsum("ij,...j->...i", R_NED_ZUP.T, _as_float(p_ned))


def body_to_camera_poses(T_w_body, T_body_cam=None) -> np.ndarray:
    """Camera poses ``T_w_cam = T_w_body T_body_cam`` (..., 4, 4); default Mid-Air color_left."""
    if T_body_cam is None:
        T_body_cam = se3_from_rt(R_BODY_CAM, np.zeros(3))
    return _as_float(T_w_body) @ _as_float(T_body_cam)


def midair_to_kitti_poses(T_ned_body, T_body_cam=None) -> np.ndarray:
    """Mid-Air body poses (N, 4, 4) (NED world, FRD body) -> KITTI camera poses (N, 4, 4).

    KITTI poses are camera-to-world of the first camera (x right, y down, z forward), so
    ``P_i = inv(T_w_cam0) T_w_cami`` with ``T_w_cam = T_w_body T_body_cam``.
    """
    T_w_cam = body_to_camera_poses(T_ned_body, T_body_cam)
    return se3_inverse(T_w_cam[0]) @ T_w_cam


# ----------------------------------------------------------------------------- cameras


def intrinsics_from_fov(width_px: int, height_px: int, fovy_deg: float) -> np.ndarray:
    """Pinhole K (3, 3) for square pixels and a vertical field of view, principal point at centre.

    ``fy = fx = (H/2) / tan(fovy/2)``; ``cx = W/2``, ``cy = H/2`` (pixel corners at integers, as
    Mid-Air states: f = 512 px at 1024x1024 with 90 degrees).
    """
    if width_px <= 0 or height_px <= 0 or not (0.0 < fovy_deg < 180.0):
        raise ValueError(f"bad camera: {width_px}x{height_px} px, fovy {fovy_deg} deg")
    f = (height_px / 2.0) / np.tan(np.deg2rad(fovy_deg) / 2.0)
    return np.array([[f, 0.0, width_px / 2.0], [0.0, f, height_px / 2.0], [0.0, 0.0, 1.0]])


def intrinsics_to_pixel_centres(K) -> np.ndarray:
    """K (3, 3) in simvo's pixel convention (pixel corners at integers: pixel ``(i, j)`` covers
    ``[i, i + 1) x [j, j + 1)``, :func:`intrinsics_from_fov`, Mid-Air) -> OpenCV's (pixel centres at
    integers, what corner detectors and trackers report): the principal point moves by -0.5 px."""
    return _shift_principal_point(K, -0.5)


def intrinsics_to_pixel_corners(K) -> np.ndarray:
    """The inverse of :func:`intrinsics_to_pixel_centres` (an OpenCV calibration -> simvo's convention)."""
    return _shift_principal_point(K, 0.5)


def _shift_principal_point(K, shift_px: float) -> np.ndarray:
    K = np.array(K, dtype=np.float64, copy=True)
    K[:2, 2] += shift_px * K[2, 2]
    return K


def project_points(K, T_cam_w, points_w) -> tuple[np.ndarray, np.ndarray]:
    """Project world points (N, 3) into pixels (N, 2) with an OpenCV camera; also return depth (N,)."""
    p_cam = se3_apply(T_cam_w, points_w)
    z = p_cam[..., 2]
    uv = np.einsum("ij,...j->...i", _as_float(K), p_cam)[..., :2] / z[..., None]
    return uv, z

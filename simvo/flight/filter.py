"""Position, velocity and accelerometer bias from the IMU, corrected by gated navigation measurements.

A linear Kalman filter (the model is linear once the attitude comes from
:mod:`simvo.flight.attitude`), in the z-up world frame. State (12):

    x = [p (3, m), v (3, m/s), b (3, m/s^2, world-axes accelerometer bias and tilt error), c (3, m)]

``c`` is a *clone* of the position taken at the last camera frame (stochastic cloning, Roumeliotis
& Burdick 2002), so a navigation source can report what it really measures, the motion between two
frames, instead of a composed absolute position:

* prediction at the control rate with the world acceleration ``u = R_est f - g e_z``:
  ``p += v dt + (u - b) dt^2 / 2``, ``v += (u - b) dt`` (white acceleration noise of density
  ``accel_noise_density``, bias random walk ``sigma_bias_walk``, both per sqrt(s));
* :meth:`InertialFilter.update_displacement`: ``p - c`` measured (a metric VO's translation between
  frames, rotated into the world by the *estimated* attitude), with the source's covariance;
* :meth:`InertialFilter.update_direction`: only the direction of ``p - c`` (a monocular front end's
  up-to-scale translation), as a bearing: the angle between the measured and the estimated
  direction, ``sigma_rad`` per normal axis (extended Kalman: the Jacobian of ``(p - c) / |p - c|``);
  the distance, so the speed, comes from the IMU (its scale) and from the bearings' change as the
  path curves;
* :meth:`InertialFilter.update_height_ratio`: ``|p - c| / (c_z - ground)``, the distance since the
  clone over the clone's height above a level ground (the same front end's ground homography): the
  scale the bearings lack, tied to the height;
* :meth:`InertialFilter.update_position` / :meth:`update_velocity`: absolute measurements.

Every update is **gated**: the normalised innovation squared ``y^T S^-1 y`` must be below the
chi-square quantile of a ``gate_sigma`` (default 5, PX4 EKF2's external-vision gate) Gaussian
tail for its degrees of freedom, else the measurement is rejected and the state left as it was.
**Latency**: a measurement stamped ``t_meas`` earlier than now is fused at ``t_meas``: the filter
keeps its recent states and IMU inputs (``history_s``), goes back, updates, and re-predicts to now
(exact for a linear filter). Each update returns an :class:`UpdateResult` (accepted, NIS, dof),
and :attr:`InertialFilter.rejected_streak_s` says how long the measurements have been rejected in
a row, which the flight stack's fault detection reads.

**Consistency of the sequence**: a source biased by a little less than the gate in every frame
(a VO that reports 3.5 m/s while the IMU reads rest, with a 0.05 m sigma per frame: 2.8 sigma
each) passes every single gate and drags the velocity along (measured: 4.3 m/s after 3 s). So the
filter also tests the sequence over the last ``consistency_window_s`` of translation updates
(:attr:`InertialFilter.inconsistent`), at the same tail probability: the sum of the NIS against the
chi-square quantile of the summed degrees of freedom (errors larger than claimed), and the sum of
the *whitened* innovations ``L^-1 y`` (``S = L L^T``) of each kind, whose squared norm over ``n``
is chi-square with one update's dof for a consistent source (a persistent bias grows it with
``n``: 2.8 sigma per frame is caught after 5 frames). White errors of the size the source claims
pass both; the stack then declares a fault.

Why by hand: the state is small and linear; filterpy/GTSAM would add a dependency for a 12-state
linear filter, and the delayed-measurement replay is a few lines here.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np
from scipy.stats import chi2, norm

from simvo import geometry as geo
from simvo.errors import ConfigError

P, V, B, C = slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 12)
#: A bearing is fused only over a displacement at least this many of its own standard deviations
#: *across* it long: below, the estimated direction ``(p - c) / |p - c|`` is itself uncertain and
#: its linearisation not valid (a hovering drone's displacement is all uncertainty, and its
#: direction says nothing the filter can use). Only the uncertainty across counts: the length's
#: (along the displacement, the IMU's scale) scales the update's gain, not its direction; counted
#: too, it stopped every bearing once the along-track velocity's uncertainty reached a third of the
#: speed (high_survey: 11 s into the flight, then "no measurement accepted for 8 s").
BEARING_MIN_BASELINE_SIGMAS = 3.0
#: ... and at least this many standard deviations along it (its sign is known).
BEARING_MIN_LENGTH_SIGMAS = 1.0
N_STATE = 12


@dataclass(frozen=True)
class FilterNoise:
    """Noise model and gate of :class:`InertialFilter` (standard deviations).

    Attributes:
        accel_noise_density_mps2_sqrt_s: white acceleration error of the prediction (accelerometer
            noise, tilt error times g, thrust transients), m/s^2 per sqrt(Hz): 0.0316 is 0.5 m/s^2
            (a 3 degree tilt error) per 250 Hz sample.
        sigma_bias_walk_mps2_sqrt_s: random walk of the world-axes bias, per sqrt(s).
        initial_position_m, initial_velocity_mps, initial_bias_mps2: prior std at reset.
            (The bias prior and walk defaults cover the worst IMU of Mid-Air's family; the env sets
            both from its own IMU's datasheet: :func:`bias_noise_from_datasheet`.)
        gate_sigma: innovation gate, in standard deviations of a 1-dof Gaussian (the chi-square
            quantile of the same tail probability is used for more dof).
        min_direction_baseline_m: a direction is fused only over a displacement ``|p - c|`` of at least this (m).
        history_s: how far back a delayed measurement may be fused (and a clone taken: at least a
            monocular front end's longest keyframe span, 1 s at 25 frames of 25 Hz).
        consistency_window_s: the window of the innovation-sequence test (below).
    """

    accel_noise_density_mps2_sqrt_s: float = 0.5 / np.sqrt(250.0)
    sigma_bias_walk_mps2_sqrt_s: float = 0.02
    initial_position_m: float = 0.5
    initial_velocity_mps: float = 0.1
    initial_bias_mps2: float = 0.05
    gate_sigma: float = 5.0
    min_direction_baseline_m: float = 0.02
    history_s: float = 1.5
    consistency_window_s: float = 1.0

    def gate(self, dof: int) -> float:
        """The NIS threshold for ``dof`` degrees of freedom."""
        return float(chi2.ppf(1.0 - 2.0 * norm.sf(self.gate_sigma), dof))


@dataclass(frozen=True)
class UpdateResult:
    """Outcome of one measurement update: accepted (inside the gate), its NIS and degrees of freedom."""

    accepted: bool
    nis: float
    dof: int
    kind: str


class InertialFilter:
    """The filter of the module docstring.

    Args:
        noise: :class:`FilterNoise`.
    """

    def __init__(self, noise: FilterNoise | None = None):
        self.noise = noise or FilterNoise()
        self.reset(np.zeros(3))

    def reset(self, position_xyz: np.ndarray, velocity_xyz: np.ndarray | None = None, t_s: float = 0.0) -> None:
        """Start at a known position (and velocity, default at rest) with the prior of the noise model."""
        n = self.noise
        self.x = np.zeros(N_STATE)
        self.x[P] = np.asarray(position_xyz, float)
        if velocity_xyz is not None:
            self.x[V] = np.asarray(velocity_xyz, float)
        self.x[C] = self.x[P]
        sd = np.r_[[n.initial_position_m] * 3, [n.initial_velocity_mps] * 3, [n.initial_bias_mps2] * 3]
        self.P = np.zeros((N_STATE, N_STATE))
        self.P[:9, :9] = np.diag(sd ** 2)
        self.P[C, :] = self.P[P, :]
        self.P[:, C] = self.P[:, P]
        self.t_s = float(t_s)
        self._history: deque = deque()  # (t before the step, x, P, u, dt)
        self._mats: dict[float, tuple] = {}
        self.rejected_streak_s = 0.0
        self._last_accept_t = self.t_s
        self.last_result: UpdateResult | None = None
        self._nis_window: deque = deque()  # (t, nis, dof, kind, whitened innovation) of translation updates
        self._whitened = np.zeros(0)
        self.inconsistent = False

    # ------------------------------------------------------------------ prediction
    def _matrices(self, dt_s: float):
        m = self._mats.get(dt_s)
        if m is None:
            n = self.noise
            F = np.eye(N_STATE)
            F[P, V] = np.eye(3) * dt_s
            F[P, B] = -0.5 * dt_s * dt_s * np.eye(3)
            F[V, B] = -dt_s * np.eye(3)
            G = np.zeros((N_STATE, 3))
            G[P] = 0.5 * dt_s * dt_s * np.eye(3)
            G[V] = dt_s * np.eye(3)
            qa, qb = n.accel_noise_density_mps2_sqrt_s ** 2, n.sigma_bias_walk_mps2_sqrt_s ** 2
            Q = np.zeros((N_STATE, N_STATE))
            Q[P, P] = qa * dt_s ** 3 / 3 * np.eye(3)
            Q[P, V] = Q[V, P] = qa * dt_s ** 2 / 2 * np.eye(3)
            Q[V, V] = qa * dt_s * np.eye(3)
            Q[B, B] = qb * dt_s * np.eye(3)
            m = self._mats[dt_s] = (F, G, Q)
        return m

    def _propagate(self, u: np.ndarray, dt_s: float) -> None:
        F, G, Q = self._matrices(dt_s)
        self.x = F @ self.x + G @ u
        self.P = F @ self.P @ F.T + Q
        self.t_s += dt_s

    def predict(self, acceleration_world_mps2: np.ndarray, dt_s: float) -> None:
        """Propagate by ``dt_s`` with a measured world acceleration (3,) (gravity removed)."""
        u = np.asarray(acceleration_world_mps2, float)
        dt = float(dt_s)
        self._history.append((self.t_s, self.x.copy(), self.P.copy(), u.copy(), dt))
        while self._history and self._history[0][0] < self.t_s - self.noise.history_s:
            self._history.popleft()
        self._propagate(u, dt)

    # ------------------------------------------------------------------ delayed fusion
    def _at(self, t_meas_s: float | None, update):
        """Run ``update()`` on the state at ``t_meas_s`` (None: now), then re-predict to now."""
        if t_meas_s is None or t_meas_s >= self.t_s - 1e-9:
            return update()
        if not self._history or t_meas_s < self._history[0][0] - 1e-9:
            raise ConfigError(f"measurement at t={t_meas_s:.3f} s is older than the filter's history "
                              f"({self.noise.history_s} s before t={self.t_s:.3f} s)")
        k = max(i for i, h in enumerate(self._history) if h[0] <= t_meas_s + 1e-9)
        replay = list(self._history)[k:]
        t0, x0, P0 = replay[0][:3]
        for _ in range(len(self._history) - k):
            self._history.pop()
        self.x, self.P, self.t_s = x0.copy(), P0.copy(), t0
        result = update()
        for _, _, _, u, dt in replay:
            self._history.append((self.t_s, self.x.copy(), self.P.copy(), u, dt))
            self._propagate(u, dt)
        return result

    # ------------------------------------------------------------------ updates
    def _gated(self, H: np.ndarray, y: np.ndarray, R: np.ndarray, kind: str) -> UpdateResult:
        S = H @ self.P @ H.T + R
        try:
            Sinv_y = np.linalg.solve(S, y)
            white = np.linalg.solve(np.linalg.cholesky(S), y)
        except np.linalg.LinAlgError:
            return self._record(UpdateResult(False, float("inf"), len(y), kind))
        nis = float(y @ Sinv_y)
        self._whitened = white
        if not np.isfinite(nis) or nis > self.noise.gate(len(y)):
            return self._record(UpdateResult(False, nis, len(y), kind))
        K = np.linalg.solve(S, H @ self.P).T  # P H^T S^-1 (S symmetric)
        self.x = self.x + K @ y
        I_KH = np.eye(N_STATE) - K @ H
        self.P = I_KH @ self.P @ I_KH.T + K @ R @ K.T  # Joseph form: stays symmetric positive
        return self._record(UpdateResult(True, nis, len(y), kind))

    def _record(self, result: UpdateResult) -> UpdateResult:
        self.last_result = result
        if result.accepted and result.kind in ("displacement", "displacement-over-height", "direction", "height-ratio",
                                               "position", "velocity"):
            # accepted ones only: an outlier is the gate's; the sequence test is for what passes it
            w = self._nis_window
            w.append((self.t_s, result.nis, result.dof, result.kind, self._whitened))
            while w and w[0][0] < self.t_s - self.noise.consistency_window_s:
                w.popleft()
            total, dof = sum(e[1] for e in w), sum(e[2] for e in w)
            same = [e[4] for e in w if e[3] == result.kind]
            mean_sq = float(np.sum(np.sum(same, axis=0) ** 2)) / len(same)
            if len(w) >= 5 and (total > self.noise.gate(dof) or mean_sq > self.noise.gate(result.dof)):
                self.inconsistent = True
        if result.accepted:
            self._last_accept_t = self.t_s
            self.rejected_streak_s = 0.0
        else:
            self.rejected_streak_s = self.t_s - self._last_accept_t
        return result

    def update_position(self, position_xyz, cov_m2, *, t_meas_s: float | None = None) -> UpdateResult:
        """Absolute position (3,) m with covariance (3, 3) m^2."""
        H = np.zeros((3, N_STATE))
        H[:, P] = np.eye(3)
        z = np.asarray(position_xyz, float)
        return self._at(t_meas_s, lambda: self._gated(H, z - self.x[P], _cov3(cov_m2), "position"))

    def update_velocity(self, velocity_xyz, cov_m2_s2, *, t_meas_s: float | None = None) -> UpdateResult:
        """Absolute velocity (3,) m/s, world axes, with covariance (3, 3)."""
        H = np.zeros((3, N_STATE))
        H[:, V] = np.eye(3)
        z = np.asarray(velocity_xyz, float)
        return self._at(t_meas_s, lambda: self._gated(H, z - self.x[V], _cov3(cov_m2_s2), "velocity"))

    def update_displacement(self, displacement_world_m, cov_m2, *, t_meas_s: float | None = None) -> UpdateResult:
        """``p - c`` (3,) m, world axes, with covariance (3, 3): the motion since the last :meth:`clone`."""
        H = np.zeros((3, N_STATE))
        H[:, P], H[:, C] = np.eye(3), -np.eye(3)
        z = np.asarray(displacement_world_m, float)
        return self._at(t_meas_s, lambda: self._gated(H, z - (self.x[P] - self.x[C]), _cov3(cov_m2), "displacement"))

    def update_direction(self, direction_world, sigma_rad: float, *, t_meas_s: float | None = None) -> UpdateResult:
        """The unit direction (3,) of ``p - c`` (world axes), 1-sigma ``sigma_rad`` per normal axis.

        A bearing (extended Kalman) update: the residual is the angle between the measured
        direction and the estimated ``u = (p - c) / |p - c|``, in the measured direction's tangent
        plane, with the Jacobian ``basis (I - u u^T) / |p - c|``. It has no component along ``u``:
        a direction says nothing about the distance, so it cannot shrink or stretch the IMU's
        displacement (a linear ``basis (p - c) = 0`` form with a metric noise does: a direction a
        few degrees off, against a displacement far less certain along the flight than across it,
        pulls the along-track velocity down, measured: 1.8 m/s estimated at a true 9 m/s after 3 s).
        Displacements under ``min_direction_baseline_m``, under :data:`BEARING_MIN_BASELINE_SIGMAS`
        of their own standard deviation across them or under :data:`BEARING_MIN_LENGTH_SIGMAS` along
        them, are not fused (no baseline: returns not accepted, without
        counting as a rejection).
        """
        d = np.asarray(direction_world, float)
        d = d / max(np.linalg.norm(d), 1e-12)
        basis = geo.normal_basis(d)  # (2, 3)

        def update():
            dist, u, P_disp, sigma_across = self._displacement_since_clone()
            if u is None:  # under the floor (a zero displacement has no direction)
                return UpdateResult(False, float("nan"), 2, "direction-baseline")
            sigma_along = float(np.sqrt(max(u @ P_disp @ u, 0.0)))
            if dist < max(self.noise.min_direction_baseline_m, BEARING_MIN_BASELINE_SIGMAS * sigma_across,
                          BEARING_MIN_LENGTH_SIGMAS * sigma_along):
                return UpdateResult(False, float("nan"), 2, "direction-baseline")
            J = basis @ (np.eye(3) - np.outer(u, u)) / dist  # d(basis u)/d(p - c)
            H = np.zeros((2, N_STATE))
            H[:, P], H[:, C] = J, -J
            sigma = max(float(sigma_rad), 1e-6)
            return self._gated(H, -basis @ u, np.eye(2) * sigma ** 2, "direction")

        return self._at(t_meas_s, update)

    def _displacement_since_clone(self):
        """``(|p - c|, its unit direction u, its covariance (3, 3), the largest 1-sigma across u)``; below
        ``min_direction_baseline_m`` only the length is computed (u, the covariance and sigma are None)."""
        disp = self.x[P] - self.x[C]
        dist = float(np.linalg.norm(disp))
        if dist < self.noise.min_direction_baseline_m:
            return dist, None, None, None
        P_disp = self.P[P, P] + self.P[C, C] - self.P[P, C] - self.P[C, P]
        u = disp / dist
        across = geo.normal_basis(u)
        sigma_across = float(np.sqrt(max(np.linalg.eigvalsh(across @ P_disp @ across.T)[-1], 0.0)))
        return dist, u, P_disp, sigma_across

    def _clone_height(self, ground_z_m: float) -> float | None:
        """The clone's height above the level ground at ``ground_z_m`` (m), or None where it is less than 5 of
        its own sigmas, or 0.2 m: too uncertain (or too low) to scale a measurement by."""
        h = float(self.x[C][2]) - float(ground_z_m)
        sigma_h = float(np.sqrt(max(self.P[C, C][2, 2], 0.0)))
        return None if h < max(0.2, 5.0 * sigma_h) else h

    def update_height_ratio(self, ratio: float, sigma: float, *, ground_z_m: float = 0.0,
                            t_meas_s: float | None = None) -> UpdateResult:
        """``|p - c| / (c_z - ground_z_m)``: the distance since the clone over the clone's height above a
        level ground at world height ``ground_z_m`` (a monocular front end's ground homography), 1-sigma
        ``sigma``.

        An extended Kalman update with ``d ratio / d(p - c) = u^T / h`` and ``d ratio / d c_z =
        -|p - c| / h^2`` (``u`` the estimated displacement's direction, ``h`` the clone's height): it
        gives the IMU's distance a scale the bearings do not (in cruise the along-track speed is
        otherwise the accelerometer's random walk), and ties it to the height, which the take-off
        knows only to its prior. Not fused (not accepted, not a rejection: kind
        ``"height-ratio-baseline"``) where the direction ``u`` itself is not known (the bearing's
        baseline conditions across the displacement) or the clone is less than 5 of its own height
        sigmas, or 0.2 m, above the ground."""
        def update():
            dist, u, _, sigma_across = self._displacement_since_clone()
            h = self._clone_height(ground_z_m)
            no_baseline = UpdateResult(False, float("nan"), 1, "height-ratio-baseline")
            if u is None or h is None or dist < BEARING_MIN_BASELINE_SIGMAS * sigma_across:
                return no_baseline
            H = np.zeros((1, N_STATE))
            H[0, P] = u / h
            H[0, C] = -u / h
            H[0, C.start + 2] -= dist / h ** 2
            y = np.array([float(ratio) - dist / h])
            return self._gated(H, y, np.array([[max(float(sigma), 1e-9) ** 2]]), "height-ratio")

        return self._at(t_meas_s, update)

    def update_displacement_over_height(self, displacement_over_height, cov, *, ground_z_m: float = 0.0,
                                        t_meas_s: float | None = None) -> UpdateResult:
        """``(p - c) / (c_z - ground_z_m)`` (3,), world axes, covariance (3, 3): the motion since the clone over the
        clone's height above a level ground at world height ``ground_z_m`` (a VO of translation over height).

        An extended Kalman update with ``d z / d(p - c) = I / h`` and ``d z / d c_z = -(p - c) / h^2``: the
        images give the motion in heights and the filter's height gives it metres, while the IMU's
        accelerations tie the height down in turn. Not fused (kind ``"over-height-baseline"``, neither accepted
        nor a rejection) where the clone is less than 5 of its own height sigmas, or 0.2 m, above the ground."""
        def update():
            h = self._clone_height(ground_z_m)
            if h is None:
                return UpdateResult(False, float("nan"), 3, "over-height-baseline")
            disp = self.x[P] - self.x[C]
            H = np.zeros((3, N_STATE))
            H[:, P] = np.eye(3) / h
            H[:, C] = -np.eye(3) / h
            H[:, C.start + 2] -= disp / h ** 2
            z = np.asarray(displacement_over_height, float)
            return self._gated(H, z - disp / h, _cov3(cov), "displacement-over-height")

        return self._at(t_meas_s, update)

    def clone(self, *, t_meas_s: float | None = None) -> None:
        """``c <- p`` (with its correlations): the next displacement or direction refers to now."""
        def do():
            self.x[C] = self.x[P]
            self.P[C, :] = self.P[P, :]
            self.P[:, C] = self.P[:, P]
            self.P[C, C] = self.P[P, P]

        self._at(t_meas_s, do)

    # ------------------------------------------------------------------ read-out
    @property
    def history_start_s(self) -> float:
        """The oldest time a delayed update or clone can be applied at."""
        return float(self._history[0][0]) if self._history else self.t_s

    @property
    def position_xyz(self) -> np.ndarray:
        return self.x[P].copy()

    @property
    def velocity_xyz(self) -> np.ndarray:
        return self.x[V].copy()

    @property
    def accel_bias_xyz(self) -> np.ndarray:
        return self.x[B].copy()

    @property
    def position_cov_m2(self) -> np.ndarray:
        return self.P[P, P].copy()


def bias_noise_from_datasheet(accel_noise_per_reading_mps2: float, alignment_readings: int,
                              accel_initial_bias_mps2: float, accel_bias_walk_mps2_sqrt_s: float,
                              gyro_noise_density_rad_sqrt_s: float, gravity_mps2: float = 9.81) -> tuple[float, float]:
    """``(initial_bias_mps2, sigma_bias_walk_mps2_sqrt_s)`` of the filter's bias state for one IMU.

    The state is the world-axes acceleration error: the accelerometer's bias **and** the attitude
    estimate's tilt error times g. At take-off the tilt error is what the ground alignment's mean
    leaves (its noise per reading over ``sqrt(n)``, as an acceleration); then it random-walks with
    the gyroscope (angle random walk times g) while the bias walks with the accelerometer's own
    walk. Both from the IMU's datasheet. The fixed defaults of :class:`FilterNoise` (0.05, 0.02/sqrt(s))
    cover the worst IMU of the family; for a given IMU they let the bearings move the along-track
    acceleration error by what they cannot see (measured on the VIO suite at 128 px: 15/27, final
    error 2.59 m, drift 6.2 %; with this IMU's figures: see the issue notes)."""
    prior = float(np.hypot(accel_initial_bias_mps2, accel_noise_per_reading_mps2 / np.sqrt(max(alignment_readings, 1))))
    walk = float(np.hypot(accel_bias_walk_mps2_sqrt_s, gravity_mps2 * gyro_noise_density_rad_sqrt_s))
    return prior, walk


def _cov3(cov) -> np.ndarray:
    c = np.asarray(cov, float)
    if c.ndim == 0:
        return np.eye(3) * float(c)
    if c.shape == (3,):
        return np.diag(c)
    if c.shape != (3, 3) or not np.all(np.isfinite(c)):
        raise ConfigError(f"a measurement covariance must be a finite scalar, (3,) or (3, 3), got shape {c.shape}")
    return c

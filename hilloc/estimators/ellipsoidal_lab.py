"""The ellipsoidal filter and the EKF on the lab's detections, behind the polytope localizer's
``predict(dt_s)`` / ``update(detections_by_sensor)`` / ``state`` interface.

The state is the marker's position (x, y) on an omnidirectional robot (Li et al. 2023, Sec. 6.5).
- Motion: x+ = x + v_max dt w, ||w|| <= 1: the disk of reach is exactly an ellipsoid (L_a = 0).
- Each detection is two scalar data from lidar i at calibrated pose (s_i, phi_i): the range
  |p - s_i| (+- e_r) and the bearing atan2(p - s_i) - phi_i (+- e_a). The calibrated pose is
  known to +-u_xy in x and y and +-u_phi in heading; this is folded into the bounds soundly:
  e_r + sqrt(2) u_xy, and e_a + u_phi + asin(sqrt(2) u_xy / r_min), r_min the least distance
  from s_i to the ellipsoid. The range and bearing maps are nonlinear; their Hessian norms are
  1 / r and 1 / r^2, so over the ellipsoid m <= 1 / r_min and 1 / r_min^2 (Appendix C).
  With s_i inside the ellipsoid no bound exists and the detection is left out (counted).
- Clutter: as the live loop's model, a lidar's detections hold the bar among them. A detection
  whose data the ellipsoid provably cannot produce is discarded; if one is left it is used;
  if several are, the set becomes a disk over the union of their sectors' parts (counted as
  ambiguous); if none is, the assumption was violated: a fault, the state left as it was.
  While a lidar is not clear of the set (no Hessian bound, e.g. the first, field-wide set),
  the set is intersected with a disk covering the detection's annular sector instead.
The EKF takes the same data, and picks the detection nearest in Mahalanobis distance (standard
gating; no guarantee). R is Calafiore's (bound = 3.5 sigma: the calibrated bounds are maxima
over thousands of detections). Its motion model is the tracking community's for a target
without odometry, nearly constant velocity (state (x, y, vx, vy), white acceleration of
sigma_a = v_max / 5 s): a robot keeps its velocity for seconds, which a random walk cannot
represent. The random walk (``motion="random-walk"``, Q = (v_max dt / k)^2 I; Calafiore's
conversion k = 3.5) lags behind such a robot and its 99 % ellipse misses it (docs/results.md).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from hilloc.estimators.ekf import ExtendedKalmanFilter, confidence_radius
from hilloc.estimators.ellipsoidal import (
    EllipsoidalConfig,
    EllipsoidalFilter,
    EllipsoidalState,
    Remainder,
    appendix_c_remainder,
)
from hilloc.estimators.ellipsoids import Ellipsoid, intersect_ellipsoids
from hilloc.estimators.types import Detection

#: The EKF's (random-walk motion, measurement) bound / sigma: v_max dt = sqrt 2 sigma (a move of v_max dt in
#: a random direction), Calafiore's 3.5 for the data.
EKF_BOUND_TO_SIGMA = (math.sqrt(2.0), 3.5)


@dataclass(frozen=True)
class LidarPose:
    """A lidar's calibrated pose, how well it is known, and its noise bounds."""

    x_m: float
    y_m: float
    heading_rad: float
    bearing_bound_rad: float
    range_bound_m: float
    position_uncertainty_m: float = 0.0
    heading_uncertainty_rad: float = 0.0


def lidar_pose_of(calibration) -> LidarPose:
    """From a lidar's calibration (anything with ``hilloc.config.LidarCalibration``'s fields)."""
    c = calibration
    return LidarPose(c.x_m, c.y_m, c.heading_rad, c.bearing_bound_rad, c.range_bound_m,
                     c.position_uncertainty_m, c.heading_uncertainty_rad)  # fmt: skip


@dataclass(frozen=True)
class OmnidirectionalProcess:
    """x+ = x + v_max dt w, ||w|| <= 1."""

    max_speed_mps: float

    def linearize(self, x, dt_s, control):
        return np.array(x, dtype=float), np.eye(2), np.eye(2) * self.max_speed_mps * dt_s

    def remainder(self, ellipsoid, dt_s, control):
        return None


def _wrap(angle: float) -> float:
    return math.remainder(angle, 2 * math.pi)


def _least_distance(ellipsoid: Ellipsoid, point: tuple[float, float]) -> float:
    """A lower bound on the distance from ``point`` to the ellipsoid (<= 0: inside or touching)."""
    return math.hypot(ellipsoid.center[0] - point[0], ellipsoid.center[1] - point[1]) - ellipsoid.spectral_radius


@dataclass(frozen=True)
class _Scalar:
    """One scalar datum of a lidar: range (kind "range") or bearing ("bearing")."""

    lidar: LidarPose
    kind: str
    half_width: float
    hessian_bound: float

    def linearize(self, x):
        dx, dy = x[0] - self.lidar.x_m, x[1] - self.lidar.y_m
        r2 = dx * dx + dy * dy
        if self.kind == "range":
            r = math.sqrt(r2)
            return np.array([r]), np.array([[dx / r, dy / r]])
        return np.array([_wrap(math.atan2(dy, dx) - self.lidar.heading_rad)]), np.array([[-dy / r2, dx / r2]])

    def noise(self):
        return np.array([[self.half_width]])

    def residual(self, y, y_hat):
        d = float(np.atleast_1d(y)[0] - np.atleast_1d(y_hat)[0])
        return np.array([_wrap(d) if self.kind == "bearing" else d])

    def remainder(self, ellipsoid: Ellipsoid) -> Remainder | None:
        return appendix_c_remainder(np.array([self.hessian_bound]), ellipsoid)


def lidar_data(lidar: LidarPose, det: Detection, ellipsoid: Ellipsoid) -> list[tuple[float, _Scalar]] | None:
    """The detection's range and bearing as scalar data with sound bounds about the marker
    *now*, or None when the lidar is not clear of the ellipsoid (no Hessian bound).

    ``det.motion_slack_m`` = s: the marker may have moved by s since the detection (the live
    loop folds detections at their own time): the range bound grows by s, the bearing bound by
    asin(s / rho), rho a lower bound on the lidar-marker distance at the detection's time
    (docs/ellipsoidal.md, claim 8). Too close for that bound, the bearing is left out."""
    r_min = _least_distance(ellipsoid, (lidar.x_m, lidar.y_m)) * (1 - 1e-12)
    if r_min <= 0:
        return None
    u = math.sqrt(2.0) * lidar.position_uncertainty_m
    if u >= r_min:
        return None
    s = det.motion_slack_m
    data = []
    turn = _slack_turn(det, lidar.range_bound_m, r_min - u, s)
    if turn is not None:
        e_a = lidar.bearing_bound_rad + lidar.heading_uncertainty_rad + math.asin(u / r_min) + turn
        data.append((det.bearing_rad, _Scalar(lidar, "bearing", e_a * (1 + 1e-12), 1.0 / (r_min * r_min))))
    if det.range_m is not None:
        data.insert(0, (det.range_m, _Scalar(lidar, "range", (lidar.range_bound_m + u + s) * (1 + 1e-12), 1.0 / r_min)))
    return data


def _slack_turn(det: Detection, range_bound_m: float, nearest_now_m: float, slack_m: float) -> float | None:
    """asin(s / rho): how far the direction to a marker that moved by s can turn, rho a lower
    bound on the distance at the detection's time (the measured range less its bound, or the
    least distance now less s); None when rho <= s (no bound). 0 without slack."""
    if slack_m == 0.0:
        return 0.0
    rho = nearest_now_m - slack_m
    if det.range_m is not None:
        rho = max(rho, det.range_m - range_bound_m)
    rho *= 1 - 1e-12
    if rho <= slack_m:
        return None
    return math.asin(min(1.0, slack_m / rho)) * (1 + 1e-12)


def sector_disk(lidar: LidarPose, det: Detection) -> Ellipsoid:
    """A disk containing every position the detection allows (its annular sector).

    Centre m at the measured range along the measured bearing; over the sector
    |p - m|^2 = (rho - r)^2 + 4 rho r sin^2(dphi / 2) is largest at rho = r +- e_r and |dphi| = e_a
    (|dphi| <= pi). The lidar's pose uncertainty widens e_a by u_phi and the radius by sqrt(2) u_xy;
    a marker that may have moved by ``det.motion_slack_m`` since widens it by that. Angle-only
    detections are cut at 10 m.
    """
    e_a = min(lidar.bearing_bound_rad + lidar.heading_uncertainty_rad, math.pi)
    r = det.range_m if det.range_m is not None else 5.0
    e_r = lidar.range_bound_m if det.range_m is not None else 5.0
    direction = lidar.heading_rad + det.bearing_rad
    centre = np.array([lidar.x_m + r * math.cos(direction), lidar.y_m + r * math.sin(direction)])
    # (rho - r)^2 + 4 rho r sin^2(e_a / 2): the same value without the cancellation of
    # rho^2 + r^2 - 2 rho r cos(e_a), which lost ~5e-9 relative for bounds of 0.01 deg / 0.1 mm
    # (review 5); every term is now a sum of positives, correct to a few ulps.
    half_sine = math.sin(0.5 * e_a)
    reach = max(math.sqrt((rho - r) ** 2 + 4.0 * rho * r * half_sine * half_sine) for rho in (max(r - e_r, 0), r + e_r))
    # + the centre's rounding (a few ulps of the coordinates' magnitude)
    rounding = 8 * 2.0**-52 * (abs(lidar.x_m) + abs(lidar.y_m) + r) + 1e-12
    radius = (reach + math.sqrt(2.0) * lidar.position_uncertainty_m + det.motion_slack_m) * (1 + 1e-9) + rounding
    return Ellipsoid(centre, np.eye(2) * radius * radius)


@dataclass(frozen=True)
class LabJudgement:
    """The check against ground truth at one step."""

    marker_inside: bool
    area_m2: float
    guaranteed: bool


@dataclass(frozen=True)
class LabStepStatus:
    """The outcome of one update: ``ok`` False when no detection of some lidar was possible
    (a bound or the one-bar assumption violated); the state is then left as it was."""

    ok: bool
    used: int = 0
    ambiguous: int = 0
    skipped: int = 0
    cause: str | None = None


class EllipsoidalLabLocalizer:
    """Calafiore's filter on the lab: ``state.ellipsoid`` contains the marker while the bounds hold."""

    def __init__(
        self,
        lidars: Sequence[LidarPose],
        max_speed_mps: float,
        initial: Ellipsoid,
        config: EllipsoidalConfig | None = None,
    ) -> None:
        self.lidars = tuple(lidars)
        self.filter = EllipsoidalFilter(OmnidirectionalProcess(max_speed_mps), initial, config)
        self.ambiguous = 0
        self.skipped = 0

    @property
    def state(self) -> EllipsoidalState:
        return self.filter.state

    def predict(self, dt_s: float, control=None) -> None:
        self.filter.predict(dt_s, control)

    def restore(self, state: EllipsoidalState) -> None:
        self.filter.restore(state)

    def reinitialize(self, initial: Ellipsoid) -> None:
        self.filter.reinitialize(initial)

    def intersect_with(self, ellipsoid: Ellipsoid, cause: str) -> LabStepStatus:
        """Intersect with another set known to contain the marker (a late detection's way in)."""
        joint = intersect_ellipsoids(self.state.ellipsoid, ellipsoid)
        if joint is None:
            return LabStepStatus(False, cause=cause)
        self.filter.restore(EllipsoidalState(joint, self.state.guaranteed))
        return LabStepStatus(True)

    def fold_late(self, detections_by_sensor: Mapping[int, Sequence[Detection]], lag_s: float) -> LabStepStatus:
        """Detections ``lag_s`` seconds older than the set (the live loop's late detections):
        grow by v_max lag (the bound is symmetric, so this holds where the marker was then),
        update, grow again and intersect with the current set. On an empty result the state is
        left as it was."""
        now = self.state
        self.predict(lag_s)
        status = self.update(detections_by_sensor)
        if not status.ok:
            self.restore(now)
            return status
        self.predict(lag_s)
        joint = self.intersect_with(now.ellipsoid, "a late detection and the current set")
        if not joint.ok:
            self.restore(now)
            return joint
        return status

    def outline(self, samples: int = 64) -> np.ndarray:
        """The set's boundary, (samples + 1, 2), for drawing."""
        return self.state.ellipsoid.outline(samples)

    def judge(self, truth_xy) -> LabJudgement:
        """Containment of the true marker (exact near the boundary). The body set is the marker
        set grown by the robot's radius, so it holds the true robot disk exactly when this holds."""
        ellipsoid = self.state.ellipsoid
        return LabJudgement(
            ellipsoid.contains(np.asarray(truth_xy, float)), ellipsoid.volume_2d(), self.state.guaranteed
        )

    def update(self, detections_by_sensor: Mapping[int, Sequence[Detection]]) -> LabStepStatus:
        """Each lidar's detections in turn: gate, then the chosen one's range and bearing."""
        before = self.filter.state
        used = ambiguous = skipped = 0
        for i, dets in detections_by_sensor.items():
            if not 0 <= i < len(self.lidars):
                raise ValueError(f"detections for lidar {i}, but there are {len(self.lidars)} lidars")
            if not dets:
                continue
            lidar, prior = self.lidars[i], self.filter.state.ellipsoid
            gated = [(det, lidar_data(lidar, det, prior)) for det in dets]
            if any(data is None for _det, data in gated):
                # The lidar is not clear of the set (e.g. the first, field-wide set): no Hessian
                # bound, so intersect with a disk that covers the detection's annular sector.
                joints = [j for j in (intersect_ellipsoids(prior, sector_disk(lidar, d)) for d in dets) if j]
                if not joints:
                    self.filter.restore(before)
                    return LabStepStatus(False, used, ambiguous, skipped, f"lidar {i}: no detection fits the set")
                if len(joints) > 1:
                    ambiguous += 1
                self.filter.restore(EllipsoidalState(cover_union(joints), self.filter.state.guaranteed))
                used += len(joints) == 1
                skipped += 1
                continue
            fits = [det for det, data in gated if not any(_provably_inconsistent(prior, y, m) for y, m in data)]
            if not fits:
                self.filter.restore(before)
                return LabStepStatus(False, used, ambiguous, skipped, f"lidar {i}: no detection fits the set")
            if len(fits) > 1:
                # Which one is the bar is unknown: a disk over the union of their sectors' parts.
                joints = [j for j in (intersect_ellipsoids(prior, sector_disk(lidar, d)) for d in fits) if j]
                if joints:
                    self.filter.restore(EllipsoidalState(cover_union(joints), self.filter.state.guaranteed))
                ambiguous += 1
                continue
            for kind in ("range", "bearing"):
                # Bounds are recomputed on the current set (r_min grows as the set shrinks).
                data = lidar_data(lidar, fits[0], self.filter.state.ellipsoid)
                match = [(y, m) for y, m in data or [] if m.kind == kind]
                if not match:
                    continue
                status = self.filter.update(np.array([match[0][0]]), match[0][1])
                if not status.ok:
                    self.filter.restore(before)
                    return LabStepStatus(False, used, ambiguous, skipped, f"lidar {i}: {status.fault}")
            # The sector's covering disk is a second, independent outer set: intersect with it too.
            joint = intersect_ellipsoids(self.filter.state.ellipsoid, sector_disk(lidar, fits[0]))
            if joint is None:
                self.filter.restore(before)
                return LabStepStatus(
                    False, used, ambiguous, skipped, f"lidar {i}: the detection's sector misses the set"
                )
            self.filter.restore(EllipsoidalState(joint, self.filter.state.guaranteed))
            used += 1
        self.ambiguous += ambiguous
        self.skipped += skipped
        return LabStepStatus(True, used, ambiguous, skipped)


def _provably_inconsistent(prior: Ellipsoid, y: float, model: _Scalar) -> bool:
    """No point of ``prior`` can produce y: |y - h(c)| > D + reach of C over the set + remainder."""
    h, c = model.linearize(prior.center)
    innovation = float(model.residual(np.array([y]), h)[0])
    extra = float(model.remainder(prior).L[0, 0]) * prior.spectral_radius
    return abs(innovation) > (model.half_width + prior.half_width(c[0]) + extra) * (1 + 1e-12)


@dataclass(frozen=True)
class NearlyConstantVelocity:
    """The tracking community's model for a target without odometry: state (x, y, vx, vy),
    p+ = p + v dt, v+ = v + a dt with white acceleration of sigma_a per axis, so per axis
    Q = sigma_a^2 [[dt^3 / 3, dt^2 / 2], [dt^2 / 2, dt]] (B with B B^T = Q, bound / sigma 1)."""

    accel_sigma_mps2: float

    def linearize(self, x, dt_s, control):
        f = np.eye(4)
        f[0, 2] = f[1, 3] = dt_s
        q1 = self.accel_sigma_mps2**2 * np.array([[dt_s**3 / 3, dt_s**2 / 2], [dt_s**2 / 2, dt_s]])
        q = np.zeros((4, 4))
        q[np.ix_((0, 2), (0, 2))] = q[np.ix_((1, 3), (1, 3))] = q1
        b = np.linalg.cholesky(q) if dt_s > 0 and self.accel_sigma_mps2 > 0 else np.zeros((4, 4))
        return f @ np.asarray(x, dtype=float), f, b

    def remainder(self, ellipsoid, dt_s, control):
        return None


@dataclass(frozen=True)
class _PositionDatum:
    """A lidar datum about the position part of a longer state (its Jacobian padded with zeros)."""

    scalar: _Scalar
    dim: int

    @property
    def half_width(self) -> float:
        return self.scalar.half_width

    def linearize(self, x):
        h, c = self.scalar.linearize(np.asarray(x)[:2])
        return h, np.hstack((c, np.zeros((1, self.dim - 2))))

    def noise(self):
        return self.scalar.noise()

    def residual(self, y, y_hat):
        return self.scalar.residual(y, y_hat)


class EkfLabLocalizer:
    """The EKF on the same data (nearest-neighbour gating among a lidar's detections).

    ``motion``: "constant-velocity" (default; ``NearlyConstantVelocity`` with
    ``accel_sigma_mps2``, default v_max / 5 s: the robot's velocity changes by its whole range
    over seconds, not from one scan to the next) or "random-walk" (x+ = x + w, Q =
    (v_max dt / k)^2 I with k = ``bound_to_sigma[0]``; Calafiore's conversion is k = 3.5).
    R: bound / ``bound_to_sigma[1]`` (3.5, Calafiore's). ``state`` is the 99 % ellipse of the
    position (chi-square r for 2 degrees of freedom)."""

    def __init__(self, lidars: Sequence[LidarPose], max_speed_mps: float, mean, covariance,
                 bound_to_sigma: tuple[float, float] = EKF_BOUND_TO_SIGMA, motion: str = "constant-velocity",
                 accel_sigma_mps2: float | None = None) -> None:  # fmt: skip
        if motion not in ("constant-velocity", "random-walk"):
            raise ValueError(f"EkfLabLocalizer: motion must be constant-velocity or random-walk, got {motion!r}")
        self.lidars = tuple(lidars)
        self.dim = 4 if motion == "constant-velocity" else 2
        self.max_speed_mps = max_speed_mps
        if motion == "constant-velocity":
            sigma_a = accel_sigma_mps2 if accel_sigma_mps2 is not None else max_speed_mps / 5.0
            process, motion_to_sigma = NearlyConstantVelocity(sigma_a), 1.0
        else:
            process, motion_to_sigma = OmnidirectionalProcess(max_speed_mps), bound_to_sigma[0]
        self.radius = confidence_radius(0.99, 2)
        self.filter = ExtendedKalmanFilter(process, *self._full(mean, covariance), bound_to_sigma=motion_to_sigma,
                                           measurement_bound_to_sigma=bound_to_sigma[1])  # fmt: skip

    def _full(self, mean, covariance) -> tuple[np.ndarray, np.ndarray]:
        """A position mean and covariance extended by a velocity at rest, sigma v_max / sqrt 2
        per axis (a robot at full speed in an unknown direction), uncorrelated."""
        m, p = np.zeros(self.dim), np.zeros((self.dim, self.dim))
        m[:2], p[:2, :2] = np.asarray(mean, dtype=float)[:2], np.asarray(covariance, dtype=float)[:2, :2]
        if self.dim == 4:
            p[2:, 2:] = np.eye(2) * self.max_speed_mps**2 / 2
        return m, p

    @property
    def state(self) -> Ellipsoid:
        """The position's 99 % confidence ellipse E(mean, r^2 P), r^2 = chi-square(0.99, 2)."""
        return Ellipsoid(self.filter.mean[:2], self.radius**2 * self.filter.covariance[:2, :2])

    def predict(self, dt_s: float, control=None) -> None:
        self.filter.predict(dt_s, control)

    def restore(self, state: Ellipsoid) -> None:
        """Position back to an earlier ``state`` (mean and covariance recovered from it; the
        velocity, if any, kept and its correlation with the position dropped)."""
        m, p = self.filter.mean, self.filter.covariance
        m[:2], p[:2, :2] = state.center, state.shape / self.radius**2
        p[:2, 2:] = p[2:, :2] = 0.0
        self.filter.reset(m, p)

    def reinitialize(self, mean, covariance) -> None:
        self.filter.reset(*self._full(mean, covariance))

    def fold_late(self, detections_by_sensor: Mapping[int, Sequence[Detection]], lag_s: float) -> LabStepStatus:
        """An EKF has no sound way back in time: late detections are applied as if current
        (what a filter without a state history does; the lag is ignored)."""
        return self.update(detections_by_sensor)

    def outline(self, samples: int = 64) -> np.ndarray:
        """The confidence ellipse's boundary, (samples + 1, 2), for drawing."""
        return self.state.outline(samples)

    def judge(self, truth_xy) -> LabJudgement:
        ellipsoid = self.state
        return LabJudgement(ellipsoid.contains(np.asarray(truth_xy, float)), ellipsoid.volume_2d(), False)

    def update(self, detections_by_sensor: Mapping[int, Sequence[Detection]]) -> LabStepStatus:
        used = 0
        for i, dets in detections_by_sensor.items():
            if not dets:
                continue
            lidar = self.lidars[i]
            best = min(dets, key=lambda d: self._distance(lidar, d))
            for y, model in _plain_data(lidar, best):
                self.filter.update(np.array([y]), _PositionDatum(model, self.dim))
            used += 1
        return LabStepStatus(True, used)

    def _distance(self, lidar: LidarPose, det: Detection) -> float:
        total = 0.0
        position, covariance = self.filter.mean[:2], self.filter.covariance[:2, :2]
        for y, model in _plain_data(lidar, det):
            h, c = model.linearize(position)
            sigma = model.half_width / self.filter.measurement_bound_to_sigma
            s = float(c[0] @ covariance @ c[0]) + sigma**2
            total += float(model.residual(np.array([y]), h)[0]) ** 2 / s
        return total


def _plain_data(lidar: LidarPose, det: Detection) -> list[tuple[float, _Scalar]]:
    """The EKF's data: bounds as the set filter's (the lidar's pose uncertainty and the motion
    slack folded in, at the measured range), without Hessian terms."""
    s, u = det.motion_slack_m, math.sqrt(2.0) * lidar.position_uncertainty_m
    turn = _slack_turn(det, lidar.range_bound_m, 0.0, s)
    data = []
    if turn is not None:
        near = det.range_m - lidar.range_bound_m if det.range_m is not None else 0.0
        pose = math.asin(u / near) if near > u else math.pi / 2
        data.append((det.bearing_rad, _Scalar(lidar, "bearing", lidar.bearing_bound_rad + lidar.heading_uncertainty_rad
                                              + pose + turn, 0.0)))  # fmt: skip
    if det.range_m is not None:
        data.insert(0, (det.range_m, _Scalar(lidar, "range", lidar.range_bound_m + u + s, 0.0)))
    return data


def cover_union(ellipsoids: Sequence[Ellipsoid]) -> Ellipsoid:
    """An ellipsoid containing all of them (itself if one; else a disk around their reaches)."""
    if len(ellipsoids) == 1:
        return ellipsoids[0]
    centre = np.mean([e.center for e in ellipsoids], axis=0)
    radius = max(float(np.linalg.norm(e.center - centre)) + e.spectral_radius for e in ellipsoids) * (1 + 1e-9)
    return Ellipsoid(centre, np.eye(centre.size) * radius * radius)


def ball_around(points: Sequence[tuple[float, float]]) -> Ellipsoid:
    """A disk containing the points (e.g. the test field's corners): the initial set."""
    pts = np.asarray(points, dtype=float)
    center = (pts.min(axis=0) + pts.max(axis=0)) / 2
    radius = float(np.max(np.linalg.norm(pts - center, axis=1))) * (1 + 1e-9)
    return Ellipsoid(center, np.eye(2) * radius * radius)

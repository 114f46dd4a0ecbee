"""Calibration from recorded errors (pure): lidar poses, noise bounds, clock offsets, v_max.

As in Li et al. 2023, Sec. 6.5: with OptiTrack ground truth of the robot's marker and the
lidars' detections of it, fit each lidar's pose by least squares, then take the noise bounds
from the errors of the associated detections. Done here per lidar (each gets its own e_a,
e_r), with:

- association gated against the ground truth, iterated with the fit (fit, re-gate, refit),
  the rest counted as clutter;
- the lidar-to-OptiTrack clock offset estimated per lidar (a scan of offsets, the one whose
  pose fit needs the smallest bounds: max bearing error times max range error), since errors
  grow with speed when clocks are off;
- bounds that cover the noise, not just the errors seen at the fitted pose (which are biased
  low): the largest error over the pose's half-sample spread, plus an order-statistics
  margin for the sample maximum falling short of the support (``noise_bounds``, and
  docs/soundness.md, "Calibrated bounds");
- explicit trimming only on request (``trim_fraction``, default 0), with the count of
  samples each bound no longer covers;
- v_max that bounds the ground truth's displacement over every dt, OptiTrack's jitter
  included (``speed_bound``).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np


class CalibrationError(ValueError):
    """The data cannot give a calibration; names the lidar and the reason."""


@dataclass(frozen=True)
class Samples:
    """One lidar's detections with the ground truth: times on the lidar's clock, the
    candidates per scan (bearing rad CCW, range m) and the truth track."""

    lidar_id: str
    scans: list[tuple[float, np.ndarray, np.ndarray]]  # (time, bearings, ranges) per scan


@dataclass(frozen=True)
class LidarFit:
    lidar_id: str
    x_m: float
    y_m: float
    heading_rad: float
    position_uncertainty_m: float
    heading_uncertainty_rad: float
    bearing_bound_rad: float
    range_bound_m: float
    clock_offset_s: float
    associated: int
    clutter: int
    trimmed: int
    bearing_residuals: np.ndarray = field(repr=False)
    range_residuals: np.ndarray = field(repr=False)
    true_bearings_rad: np.ndarray = field(repr=False)  # of the associated samples, from the fit
    true_ranges_m: np.ndarray = field(repr=False)


@dataclass(frozen=True)
class TruthTrack:
    """The robot's marker positions on the OptiTrack clock (frames already cleaned of
    invalid and frozen ones). Between two frames, t0 + tau0 = t1 - tau1, the robot is within
    v_max tau0 of the first and v_max tau1 of the second, so the interpolated position is
    within ``reach`` = 2 v_max tau0 tau1 / (t1 - t0) (<= v_max (t1 - t0) / 2) of the true one.
    Positions are used only where that is at most ``max_reach_m``: at 120 Hz everywhere, at
    4 Hz near the frames. Without a speed bound (``max_speed_mps`` inf) only at the frames."""

    times: np.ndarray
    xy: np.ndarray
    max_speed_mps: float = math.inf
    max_reach_m: float = 0.005

    def reach(self, t: np.ndarray) -> np.ndarray:
        """How far the interpolated position can be from the true one at times t (inf outside)."""
        t = np.asarray(t, dtype=float)
        k = np.clip(np.searchsorted(self.times, t), 1, len(self.times) - 1)
        t0, t1 = self.times[k - 1], self.times[k]
        tau0, tau1 = np.clip(t - t0, 0, None), np.clip(t1 - t, 0, None)
        with np.errstate(invalid="ignore", divide="ignore"):
            reach = np.where((tau0 == 0) | (tau1 == 0), 0.0, 2 * self.max_speed_mps * tau0 * tau1 / (t1 - t0))
        return np.where((t < self.times[0]) | (t > self.times[-1]), np.inf, reach)

    def at(self, t: np.ndarray) -> np.ndarray:
        """Positions at times t (NaN outside the track or where ``reach`` > ``max_reach_m``)."""
        t = np.asarray(t, dtype=float)
        x = np.interp(t, self.times, self.xy[:, 0], left=np.nan, right=np.nan)
        y = np.interp(t, self.times, self.xy[:, 1], left=np.nan, right=np.nan)
        far = self.reach(t) > self.max_reach_m
        x[far] = np.nan
        y[far] = np.nan
        return np.column_stack((x, y))


def _predict(pose: np.ndarray, truth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    dx, dy = truth[:, 0] - pose[0], truth[:, 1] - pose[1]
    return np.arctan2(dy, dx) - pose[2], np.hypot(dx, dy)


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


def _residuals(pose, truth, bearings, ranges, range_weight):
    b, r = _predict(pose, truth)
    return np.concatenate((_wrap(bearings - b), (ranges - r) * range_weight))


def fit_pose(pose0: np.ndarray, truth: np.ndarray, bearings: np.ndarray, ranges: np.ndarray,
             range_weight: float = 5.0, iterations: int = 20) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Gauss-Newton least squares for (x, y, heading); ``range_weight`` (rad per metre) puts
    range and bearing errors on one scale. Returns the pose and its 3x3 covariance."""
    pose = np.asarray(pose0, dtype=float).copy()
    jac = np.zeros((2 * len(bearings), 3))
    for _ in range(iterations):
        res = _residuals(pose, truth, bearings, ranges, range_weight)
        for k in range(3):
            step = np.zeros(3)
            step[k] = 1e-6
            jac[:, k] = (_residuals(pose + step, truth, bearings, ranges, range_weight) - res) / 1e-6
        delta, *_ = np.linalg.lstsq(jac, -res, rcond=None)
        pose += delta
        if np.abs(delta).max() < 1e-9:
            break
    res = _residuals(pose, truth, bearings, ranges, range_weight)
    dof = max(1, len(res) - 3)
    sigma2 = float(res @ res) / dof
    try:
        cov = np.linalg.inv(jac.T @ jac) * sigma2
    except np.linalg.LinAlgError:
        cov = np.full((3, 3), np.inf)
    pose[2] = math.remainder(pose[2], 2 * math.pi)
    return pose, cov


def _nelder_mead(f, x0: np.ndarray, scale: np.ndarray, iterations: int = 300) -> np.ndarray:
    """Minimise f from x0 (a small Nelder-Mead: the bound objective is not smooth)."""
    simplex = [x0] + [x0 + np.eye(len(x0))[k] * scale[k] for k in range(len(x0))]
    values = [f(x) for x in simplex]
    for _ in range(iterations):
        order = np.argsort(values)
        simplex = [simplex[k] for k in order]
        values = [values[k] for k in order]
        centre = np.mean(simplex[:-1], axis=0)
        worst = simplex[-1]
        reflected = centre + (centre - worst)
        fr = f(reflected)
        if fr < values[0]:
            expanded = centre + 2 * (centre - worst)
            fe = f(expanded)
            simplex[-1], values[-1] = (expanded, fe) if fe < fr else (reflected, fr)
        elif fr < values[-2]:
            simplex[-1], values[-1] = reflected, fr
        else:
            contracted = centre + 0.5 * (worst - centre)
            fc = f(contracted)
            if fc < values[-1]:
                simplex[-1], values[-1] = contracted, fc
            else:
                simplex = [simplex[0] + 0.5 * (x - simplex[0]) for x in simplex]
                values = [f(x) for x in simplex]
    return simplex[int(np.argmin(values))]


def minimax_pose(
    pose0: np.ndarray, truth: np.ndarray, bearings: np.ndarray, ranges: np.ndarray, iterations: int = 300
) -> np.ndarray:
    """The pose that needs the smallest bounds (max bearing error x max range error): with
    bounded noise this converges on the truth much faster than least squares (as 1/n, not
    1/sqrt(n)), which matters because position and heading trade off against each other."""

    def bounds_area(pose: np.ndarray) -> float:
        b, r = _predict(pose, truth)
        return float(np.max(np.abs(_wrap(bearings - b))) * np.max(np.abs(ranges - r)))

    scale = np.array([0.005, 0.005, math.radians(0.3)])
    return _nelder_mead(bounds_area, np.asarray(pose0, dtype=float), scale, iterations)


def _associate(pose, truth_at_scan, scans, gate_bearing, gate_range):
    """Per scan, the candidate nearest the truth's predicted (bearing, range), if in the gate."""
    b_pred, r_pred = _predict(pose, truth_at_scan)
    chosen_b, chosen_r, rows, clutter = [], [], [], 0
    for k, (_, bearings, ranges) in enumerate(scans):
        if len(bearings) == 0 or not np.isfinite(b_pred[k]):
            continue
        eb = np.abs(_wrap(bearings - b_pred[k]))
        er = np.abs(ranges - r_pred[k])
        score = eb / gate_bearing + er / gate_range
        best = int(np.argmin(score))
        clutter += len(bearings) - 1
        if eb[best] <= gate_bearing and er[best] <= gate_range:
            chosen_b.append(bearings[best])
            chosen_r.append(ranges[best])
            rows.append(k)
        else:
            clutter += 1
    return np.array(chosen_b), np.array(chosen_r), np.array(rows, dtype=int), clutter


#: The order-statistics margin of the bounds: from the top ``SPACING_K`` errors, for a
#: confidence of 1 - ``SPACING_ALPHA`` that the support is covered (docs/soundness.md).
SPACING_K = 10
SPACING_ALPHA = 1e-3
#: The box of poses the bounds hold over: the fitted pose +- this times ``pose_spread``.
SPREAD_FACTOR = 2.0


def support_bound(values: np.ndarray, skip: int = 0, k: int = SPACING_K, alpha: float = SPACING_ALPHA) -> float:
    """An upper confidence bound on the supremum of the distribution ``values`` are drawn
    from (independently), the ``skip`` largest left out: M_1 + r (M_1 - M_k) over the top k
    remaining, r = alpha^(-1/(k-1)) - 1. If the density is positive and continuous at the
    supremum (exactly, if it is uniform near it), the support exceeds this with probability
    alpha: the gaps below the supremum are then those of a Poisson process, and
    P(b - M_1 > r (M_1 - M_k)) = (1 + r)^-(k-1)."""
    top = np.sort(np.asarray(values, dtype=float))[::-1][skip : skip + k]
    if len(top) < k:
        raise CalibrationError(f"{len(values)} samples ({skip} trimmed): need at least {k} for a bound")
    r = alpha ** (-1.0 / (k - 1)) - 1.0
    return float(top[0] + r * (top[0] - top[-1]))


def pose_spread(pose: np.ndarray, truth: np.ndarray, bearings: np.ndarray, ranges: np.ndarray) -> np.ndarray:
    """How far (|dx|, |dy|, |d heading|) the minimax pose moves when fitted to half of the
    samples instead of all, the largest over four halves (alternate samples, alternate pairs)."""
    index = np.arange(len(bearings))
    halves = (index % 2 == 0, index % 2 == 1, index // 2 % 2 == 0, index // 2 % 2 == 1)
    spread = np.zeros(3)
    for half in halves:
        moved = minimax_pose(pose, truth[half], bearings[half], ranges[half]) - pose
        moved[2] = math.remainder(moved[2], 2 * math.pi)
        spread = np.maximum(spread, np.abs(moved))
    return spread


def curvature_terms(shift: float, nearest: float) -> tuple[float, float]:
    """How far the bearing and the range of a point at least ``nearest`` away can be from their
    first-order (affine) change when the lidar moves by at most ``shift`` < ``nearest``: the
    Hessians' norms are at most 1/(r-d)^2 and 1/(r-d) along the move, so d^2/(2(r-d)^2) and
    d^2/(2(r-d))."""
    return shift**2 / (2 * (nearest - shift) ** 2), shift**2 / (2 * (nearest - shift))


def noise_bounds(pose: np.ndarray, truth: np.ndarray, bearings: np.ndarray, ranges: np.ndarray,
                 trimmed: int = 0) -> tuple[float, float]:  # fmt: skip
    """(bearing, range) bounds on the noise of these associated samples (truth positions and
    measured bearings, ranges) at the lidar's true pose, which ``pose`` only estimates:

    - the pose's own uncertainty: the (``trimmed`` + 1)-th largest error, maximised over the
      box pose +- ``SPREAD_FACTOR`` x ``pose_spread`` (at its 8 corners: each error is affine
      in the pose up to a curvature term, added twice, so the largest absolute error is
      largest at a corner; for ``trimmed`` > 0 a lower order statistic is not convex in the
      pose, and the corners are a heuristic);
    - the sample maximum's shortfall from the support: the margin of ``support_bound`` on the
      errors at ``pose``.
    """
    spread = SPREAD_FACTOR * pose_spread(pose, truth, bearings, ranges)
    worst_b = worst_r = 0.0
    for signs in itertools.product((-1.0, 1.0), repeat=3):
        b_pred, r_pred = _predict(pose + np.array(signs) * spread, truth)
        worst_b = max(worst_b, float(np.sort(np.abs(_wrap(bearings - b_pred)))[-trimmed - 1]))
        worst_r = max(worst_r, float(np.sort(np.abs(ranges - r_pred))[-trimmed - 1]))
    b_pred, r_pred = _predict(pose, truth)
    eb, er = np.abs(_wrap(bearings - b_pred)), np.abs(ranges - r_pred)
    shift, nearest = math.hypot(spread[0], spread[1]), float(r_pred.min())
    if shift >= nearest / 2:
        raise CalibrationError(f"the pose is uncertain by {shift:.3f} m, the bar seen at {nearest:.3f} m")
    curvature_b, curvature_r = curvature_terms(shift, nearest)
    gap_b = support_bound(eb, trimmed) - float(np.sort(eb)[-trimmed - 1])
    gap_r = support_bound(er, trimmed) - float(np.sort(er)[-trimmed - 1])
    return worst_b + 2 * curvature_b + gap_b, worst_r + 2 * curvature_r + gap_r


def calibrate_lidar(
    samples: Samples,
    truth: TruthTrack,
    pose0: tuple[float, float, float],
    min_samples: int = 50,
    offsets_s: np.ndarray | None = None,
    trim_fraction: float = 0.0,
    gate: tuple[float, float] = (math.radians(20.0), 0.3),
) -> LidarFit:
    """Fit one lidar: clock offset (scan), pose (least squares with re-gating), bounds (max)."""
    if not 0 <= trim_fraction < 0.5:
        raise CalibrationError(f"{samples.lidar_id}: trim_fraction must be in [0, 0.5), got {trim_fraction}")
    scans = samples.scans
    if len(scans) < min_samples:
        raise CalibrationError(f"{samples.lidar_id}: {len(scans)} scans with detections, need at least {min_samples}")
    times = np.array([t for t, _, _ in scans])
    offsets = np.arange(-0.3, 0.3001, 0.01) if offsets_s is None else offsets_s

    def solve(offset: float, pose_start: np.ndarray, refine: int = 60, rounds: int = 2):
        at_scan = truth.at(times - offset)
        pose = pose_start
        gb, gr = gate
        for _ in range(rounds):  # fit, re-gate, refit
            b, r, rows, clutter = _associate(pose, at_scan, scans, gb, gr)
            if len(rows) < min_samples:
                return None
            pose, cov = fit_pose(pose, at_scan[rows], b, r)
            pose = minimax_pose(pose, at_scan[rows], b, r, refine)
            res = _residuals(pose, at_scan[rows], b, r, 1.0)
            n = len(rows)
            gb = max(4 * float(np.max(np.abs(res[:n]))), math.radians(1.0))
            gr = max(4 * float(np.max(np.abs(res[n:]))), 0.02)
            gb, gr = min(gb, gate[0]), min(gr, gate[1])
        b_pred, r_pred = _predict(pose, at_scan[rows])
        return pose, cov, _wrap(b - b_pred), r - r_pred, len(rows), clutter, b_pred, r_pred, (at_scan[rows], b, r)

    start = np.array(pose0, dtype=float)
    best = None

    def consider(offset: float) -> None:
        nonlocal best
        got = solve(offset, start)
        if got is None:
            return
        _, _, eb, er, _, _, _, _, _ = got
        # The bounded-error criterion: the offset whose errors need the smallest bounds.
        cost = float(np.max(np.abs(eb)) * np.max(np.abs(er)))
        if best is None or cost < best[0]:
            best = (cost, offset, got)

    # Coarse, then fine around the best coarse offset.
    coarse = offsets[:: max(1, len(offsets) // 12)]
    for offset in coarse:
        consider(float(offset))
    if best is not None:
        step = float(coarse[1] - coarse[0]) if len(coarse) > 1 else 0.0
        for offset in offsets[np.abs(offsets - best[1]) <= step]:
            consider(float(offset))
    if best is None:
        raise CalibrationError(
            f"{samples.lidar_id}: fewer than {min_samples} detections associate with the ground truth "
            f"for any clock offset in [{offsets[0]:.2f}, {offsets[-1]:.2f}] s: check the pose guess and the logs"
        )
    # The chosen offset, solved to the end: more rounds of re-gating, a finer minimax.
    offset = best[1]
    final = solve(offset, best[2][0], refine=300, rounds=3) or best[2]
    pose, cov, eb, er, n, clutter, b_true, r_true, associated = final
    at_assoc = truth.at(times - offset)
    spread = np.nanmax(at_assoc, axis=0) - np.nanmin(at_assoc, axis=0)
    if np.hypot(*spread) < 0.3:
        raise CalibrationError(
            f"{samples.lidar_id}: the robot covered only {np.hypot(*spread):.2f} m of the field in these logs; "
            "the pose is not observable: drive it over most of the field"
        )
    std = np.sqrt(np.clip(np.diag(cov), 0, None))
    # A residual can understate an error by the truth's reach at its time: the bounds add it.
    reach = float(np.max(truth.reach(times - offset)[np.isfinite(at_assoc[:, 0])], initial=0.0))
    trimmed = int(math.floor(trim_fraction * n))
    try:
        bearing_bound, range_bound = noise_bounds(pose, *associated, trimmed)
    except CalibrationError as e:
        raise CalibrationError(f"{samples.lidar_id}: {e}") from None
    if reach > 0:
        bearing_bound += float(np.arcsin(min(1.0, reach / float(np.min(r_true)))))
        range_bound += reach
    return LidarFit(
        lidar_id=samples.lidar_id,
        x_m=float(pose[0]),
        y_m=float(pose[1]),
        heading_rad=float(pose[2]),
        position_uncertainty_m=max(0.005, 5 * float(max(std[0], std[1]))),
        heading_uncertainty_rad=max(math.radians(0.2), 5 * float(std[2])),
        bearing_bound_rad=bearing_bound,
        range_bound_m=range_bound,
        clock_offset_s=offset,
        associated=n,
        clutter=clutter,
        trimmed=trimmed,
        bearing_residuals=eb,
        range_residuals=er,
        true_bearings_rad=_wrap(b_true),
        true_ranges_m=r_true,
    )


def speed_bound(truth: TruthTrack) -> tuple[float, float]:
    """(v_max, jitter). v_max bounds |z(t + dt) - z(t)| <= v_max dt for *every* t and dt >= 0
    on the track z as the calibration and the containment check read it (linear between
    frames): the live loop predicts by the time between consecutive detections of any lidar,
    which can be any dt down to 0, so no window may average the speed. A piecewise-linear
    track's largest difference quotient is its largest frame-to-frame speed (by the triangle
    inequality), so v_max is that, rounded up, plus the ``support_bound`` margin for a later
    session's speeds exceeding this one's. OptiTrack's jitter is inside these speeds, not
    subtracted: it moves z, and z is what the sets are checked against. ``jitter`` (the RMS
    of the second differences over sqrt(6), a noise estimate) is reported, not used.
    Frames not later than the one before are dropped, as the containment check drops them."""
    later = np.concatenate(([True], np.diff(truth.times) > 0))
    t, xy = truth.times[later], truth.xy[later]
    if len(t) <= SPACING_K or t[-1] - t[0] < 0.4:
        raise CalibrationError("ground truth: too short a track to bound the robot's speed")
    speeds = np.hypot(*np.diff(xy, axis=0).T) / np.diff(t)
    # The float speeds are within a few ulps of the exact ones: 1e-12 relative covers them.
    v_max = support_bound(speeds) * (1 + 1e-12)
    second = xy[2:] - 2 * xy[1:-1] + xy[:-2]
    jitter = float(np.sqrt(np.mean(np.sum(second**2, axis=1)) / 6.0))
    return v_max, jitter

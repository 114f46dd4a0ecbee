"""Calibration from recorded errors (pure): lidar poses, noise bounds, clock offsets, v_max.

As in Li et al. 2023, Sec. 6.5: with OptiTrack ground truth of the robot's marker and the
lidars' detections of it, fit each lidar's pose by least squares, then take the noise bounds
as the *maximum* errors of the associated detections. Done here per lidar (each gets its own
e_a, e_r), with:

- association gated against the ground truth, iterated with the fit (fit, re-gate, refit),
  the rest counted as clutter;
- the lidar-to-OptiTrack clock offset estimated per lidar (a scan of offsets, the one whose
  pose fit needs the smallest bounds: max bearing error times max range error), since errors
  grow with speed when clocks are off;
- explicit trimming only on request (``trim_fraction``, default 0), with the count of
  samples each bound no longer covers;
- v_max from the ground truth over windows of ``speed_window_s`` (OptiTrack's millimetre
  jitter over a 3 ms frame would read as metres per second), plus the jitter's worst
  contribution over that window.
"""

from __future__ import annotations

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
        return pose, cov, _wrap(b - b_pred), r - r_pred, len(rows), clutter, b_pred, r_pred

    start = np.array(pose0, dtype=float)
    best = None

    def consider(offset: float) -> None:
        nonlocal best
        got = solve(offset, start)
        if got is None:
            return
        _, _, eb, er, _, _, _, _ = got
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
    pose, cov, eb, er, n, clutter, b_true, r_true = solve(offset, best[2][0], refine=300, rounds=3) or best[2]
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
    bearing_errors = np.abs(eb) + np.arcsin(np.minimum(1.0, reach / r_true))
    range_errors = np.abs(er) + reach
    trimmed = int(math.floor(trim_fraction * n))
    if trimmed:
        bearing_bound = float(np.sort(bearing_errors)[-trimmed - 1])
        range_bound = float(np.sort(range_errors)[-trimmed - 1])
    else:
        bearing_bound, range_bound = float(bearing_errors.max()), float(range_errors.max())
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


def speed_bound(truth: TruthTrack, window_s: float = 0.2) -> tuple[float, float]:
    """(v_max, jitter): the largest speed over windows of ``window_s``, plus what the
    positions' jitter (the RMS of their second differences, a noise estimate) can add."""
    t, xy = truth.times, truth.xy
    if len(t) < 10 or t[-1] - t[0] < 2 * window_s:
        raise CalibrationError("ground truth: too short a track to bound the robot's speed")
    later = np.interp(t + window_s, t, xy[:, 0]), np.interp(t + window_s, t, xy[:, 1])
    valid = t + window_s <= t[-1]
    speeds = np.hypot(later[0] - xy[:, 0], later[1] - xy[:, 1])[valid] / window_s
    second = xy[2:] - 2 * xy[1:-1] + xy[:-2]
    jitter = float(np.sqrt(np.mean(np.sum(second**2, axis=1)) / 6.0))
    return float(speeds.max()) + 2 * jitter / window_s, jitter

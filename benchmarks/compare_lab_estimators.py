"""The polytope localizer, the ellipsoidal filter and the EKF on the same simulated lab detections.

    python benchmarks/compare_lab_estimators.py [--steps N] [--seeds S] [--mode uniform|extreme]
        [--ekf-motion constant-velocity|random-walk]

Li et al.'s lab (Sec. 6.5, ``hilloc.simulation.lab``): three lidars whose calibrated poses are
off by up to the stated uncertainty (+-1 cm, +-0.5 deg), one marker on an omnidirectional robot
at up to 0.10 m/s, one scan every 0.2 s, noise drawn inside the bounds (or at them). Per
estimator: the fraction of steps whose set contains the true marker (decided exactly for the
ellipsoids, by the polygon's own test for the polytope), the mean area of the set after the
first 10 steps, and the median / p99 time of predict+update. No clutter. This is the pure
estimator comparison; the live loop's wiring (``--estimators``) is not part of it.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from hilloc.estimators.ellipsoidal_lab import EkfLabLocalizer, EllipsoidalLabLocalizer, LidarPose, ball_around
from hilloc.simulation import lab
from hilloc.simulation.world import Pose2D, detect, omni_walk


def run(steps: int, seed: int, mode: str, ekf_motion: str = "constant-velocity") -> dict[str, dict[str, list[float]]]:
    rng = np.random.default_rng(seed)
    path = omni_walk((0.15, -0.65), steps, lab.SCAN_PERIOD_S, lab.MAX_SPEED_MPS, lab.DRIVE_REGION, rng)
    u, du = lab.POSITION_UNCERTAINTY_M, lab.HEADING_UNCERTAINTY_RAD
    signs = rng.choice([-1.0, 1.0], size=(3, 3))
    true_poses = [
        Pose2D(p.x + s[0] * u, p.y + s[1] * u, p.heading + s[2] * du)
        for p, s in zip(lab.LIDAR_POSES, signs, strict=True)
    ]
    lidars = [LidarPose(p.x, p.y, p.heading, lab.BEARING_BOUND_RAD, lab.RANGE_BOUND_M, u, du) for p in lab.LIDAR_POSES]
    x0, y0, x1, y1 = lab.FIELD_BOUNDS
    estimators = {
        "polytope": lab.localizer(),
        "ellipsoid": EllipsoidalLabLocalizer(lidars, lab.MAX_SPEED_MPS, ball_around([(x0, y0), (x1, y1)])),
        "ekf": EkfLabLocalizer(lidars, lab.MAX_SPEED_MPS, np.array([0.15, -0.65]), np.eye(2) * (1.0 / 3.5) ** 2,
                               motion=ekf_motion),
    }
    out = {name: {"inside": [], "area": [], "ms": []} for name in estimators}
    for k in range(1, steps + 1):
        i = k % 3
        det = detect(true_poses[i], path[k], lab.BEARING_BOUND_RAD, lab.RANGE_BOUND_M, rng, mode)
        for name, est in estimators.items():
            t0 = time.perf_counter()
            est.predict(lab.SCAN_PERIOD_S)
            est.update({i: [det]})
            out[name]["ms"].append(1e3 * (time.perf_counter() - t0))
            if name == "polytope":
                marker = est.state.markers[0]
                inside, area = marker.contains(tuple(path[k])), marker.area
            else:
                ell = est.state.ellipsoid if name == "ellipsoid" else est.state
                inside, area = ell.contains(path[k]), ell.volume_2d()
            out[name]["inside"].append(float(inside))
            if k > 10:
                out[name]["area"].append(area)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--mode", choices=("uniform", "extreme"), default="uniform")
    parser.add_argument("--ekf-motion", choices=("constant-velocity", "random-walk"), default="constant-velocity")
    args = parser.parse_args()
    merged: dict[str, dict[str, list[float]]] = {}
    for seed in range(args.seeds):
        for name, parts in run(args.steps, seed, args.mode, args.ekf_motion).items():
            for key, values in parts.items():
                merged.setdefault(name, {}).setdefault(key, []).extend(values)
    print(f"simulated lab, {args.seeds} seeds x {args.steps} scans, noise {args.mode}")
    print(f"{'estimator':12s} {'contained':>10s} {'mean area (m2)':>15s} {'median ms':>10s} {'p99 ms':>8s}")
    for name, parts in merged.items():
        ms = np.array(parts["ms"])
        print(
            f"{name:12s} {100 * np.mean(parts['inside']):9.1f}% {np.mean(parts['area']):15.4f} "
            f"{np.median(ms):10.3f} {np.percentile(ms, 99):8.3f}"
        )


if __name__ == "__main__":
    main()

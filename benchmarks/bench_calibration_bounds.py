"""Do the calibrated bounds cover the noise, and how much wider than its support are they?

    python benchmarks/bench_calibration_bounds.py [--seeds N] [--duration S]

For N seeded detection sessions (the set-up of tests/test_calibration.py: three lidars,
noise uniform in (e_a, e_r), clutter, a clock offset, 0.2 mm OptiTrack jitter), calibrate,
then print: how many bounds are below the largest noise drawn and below the support, for
the bounds (``noise_bounds``) and for the largest error at the fitted pose (the old bound);
the ratio bound / support (median, max); in how many fits the true pose is in the box of the
pose's half-sample spread; the fraction of a fresh-noise held-out session's detections
outside the bounds (``hilloc calibrate --check``'s count); v_max against the robot's top speed.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import tempfile
from pathlib import Path

import numpy as np

from hilloc.calibration import fit
from hilloc.calibration.session import calibrate, check, write_toml
from hilloc.simulation import lab
from hilloc.simulation.sessions import write_detection_session
from hilloc.simulation.world import Pose2D

HARDWARE = Path("hardware/lab.toml").read_text()
CALIBRATION = Path("calibration/lab.toml").read_text()
TRUE = {
    f"lidar{k + 1}": Pose2D(p.x + 0.03 * (k - 1), p.y - 0.02, p.heading + math.radians(1.5 * (k - 1)))
    for k, p in enumerate(lab.LIDAR_POSES)
}
BEARING = {"lidar1": math.radians(2.0), "lidar2": math.radians(4.0), "lidar3": math.radians(3.0)}
RANGE = {"lidar1": 0.03, "lidar2": 0.05, "lidar3": 0.04}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=12)
    parser.add_argument("--duration", type=float, default=90.0)
    parser.add_argument("--spread-factor", type=float, default=fit.SPREAD_FACTOR)
    args = parser.parse_args(argv)
    fit.SPREAD_FACTOR = args.spread_factor
    counts = {"new below drawn": 0, "new below support": 0, "old below drawn": 0, "old below support": 0}
    ratios, old_ratios, outside, pose_in_box, speeds = [], [], [], 0, []
    with tempfile.TemporaryDirectory() as folder:
        for seed in range(1, args.seeds + 1):
            log, held_out = Path(folder, f"drive{seed}.mcap"), Path(folder, f"held_out{seed}.mcap")
            truth = write_detection_session(log, HARDWARE, CALIBRATION, TRUE, BEARING, RANGE, clock_offset_s=0.08,
                                            duration_s=args.duration, clutter_per_scan=0.5, seed=seed)  # fmt: skip
            write_detection_session(held_out, HARDWARE, CALIBRATION, TRUE, BEARING, RANGE, clock_offset_s=0.08,
                                    duration_s=40, clutter_per_scan=0.5, seed=1000 + seed)  # fmt: skip
            data, fits, v_max, jitter = calibrate([log])
            speeds.append(v_max / truth.max_speed_mps)
            toml = Path(folder, f"fit{seed}.toml")
            write_toml(toml, data, fits, v_max, jitter, 0.0)
            outside += list(check(held_out, toml).values())
            for f in fits:
                drawn = (truth.drawn_bearing_max[f.lidar_id], truth.drawn_range_max[f.lidar_id])
                support = (BEARING[f.lidar_id], RANGE[f.lidar_id])
                new = (f.bearing_bound_rad, f.range_bound_m)
                old = (float(np.abs(f.bearing_residuals).max()), float(np.abs(f.range_residuals).max()))
                for k in range(2):
                    counts["new below drawn"] += new[k] < drawn[k]
                    counts["new below support"] += new[k] < support[k]
                    counts["old below drawn"] += old[k] < drawn[k]
                    counts["old below support"] += old[k] < support[k]
                    ratios.append(new[k] / support[k])
                    old_ratios.append(old[k] / support[k])
                pose = np.array([f.x_m, f.y_m, f.heading_rad])
                angle = f.true_bearings_rad + f.heading_rad
                seen = np.column_stack((f.x_m + f.true_ranges_m * np.cos(angle),
                                        f.y_m + f.true_ranges_m * np.sin(angle)))  # fmt: skip
                spread = fit.SPREAD_FACTOR * fit.pose_spread(pose, seen, f.true_bearings_rad + f.bearing_residuals,
                                     f.true_ranges_m + f.range_residuals)  # fmt: skip
                p = TRUE[f.lidar_id]
                error = np.abs([f.x_m - p.x, f.y_m - p.y, math.remainder(f.heading_rad - p.heading, 2 * math.pi)])
                pose_in_box += bool(np.all(error <= spread))
            sys.stderr.write(f"\rseed {seed}/{args.seeds}")
    sys.stderr.write("\n")
    n = len(ratios)
    print(f"{args.seeds} sessions x 3 lidars x (bearing, range) = {n} bounds")
    for name, value in counts.items():
        print(f"  {name:18s} {value}/{n}")
    print(f"  bound / support: median {statistics.median(ratios):.4f}, min {min(ratios):.4f}, max {max(ratios):.4f}"
          f" (old: median {statistics.median(old_ratios):.4f}, min {min(old_ratios):.4f})")  # fmt: skip
    print(f"  true pose inside the box pose +- {fit.SPREAD_FACTOR} x half-sample spread: {pose_in_box}/{n // 2}")
    print(f"  held-out detections outside the bounds: max fraction {max(outside):.4f} over {len(outside)} lidars")
    print(f"  v_max / top speed: median {statistics.median(speeds):.3f}, min {min(speeds):.3f}, max {max(speeds):.3f}")


if __name__ == "__main__":
    main()

"""Write a detection-only raw log of the lab, as `hilloc node lidar --detect` nodes record one,
for `hilloc replay` (e.g. the estimator comparison of docs/results.md).

    python benchmarks/write_lab_log.py OUT.mcap [--duration 120] [--seed 0] [--clutter 0.5]

The lidars' true poses are off the calibrated ones (calibration/lab.toml) by up to the
stated uncertainty (+-1 cm in x and y, +-0.5 deg, signs drawn), every detection's noise is
uniform within the calibrated bounds, ``--clutter`` false detections per scan on average
(uniform in bearing, 0.3-4 m), and the OptiTrack truth comes every 0.17-0.46 s, as in the
lab's exports (``hilloc.simulation.sessions.write_detection_session``).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from hilloc.config import default_path, load_calibration, load_hardware
from hilloc.simulation.sessions import write_detection_session
from hilloc.simulation.world import Pose2D


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out")
    parser.add_argument("--duration", type=float, default=120.0)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--clutter", type=float, default=0.5, help="false detections per scan (mean)")
    args = parser.parse_args()
    hardware_path, calibration_path = default_path("hardware/lab.toml"), default_path("calibration/lab.toml")
    hardware = load_hardware(hardware_path)
    calibration = load_calibration(calibration_path, hardware)
    rng = np.random.default_rng(args.seed)
    poses, bearing, ranges = {}, {}, {}
    for c in calibration.lidars:
        sx, sy, sh = rng.choice([-1.0, 1.0], size=3)
        u, du = c.position_uncertainty_m, c.heading_uncertainty_rad
        poses[c.lidar_id] = Pose2D(c.x_m + sx * u, c.y_m + sy * u, c.heading_rad + sh * du)
        bearing[c.lidar_id], ranges[c.lidar_id] = c.bearing_bound_rad, c.range_bound_m
    write_detection_session(Path(args.out), hardware_path.read_text(), calibration_path.read_text(), poses, bearing,
                            ranges, duration_s=args.duration, max_speed_mps=calibration.max_speed_mps,
                            clutter_per_scan=args.clutter, seed=args.seed, truth_period_s=(0.17, 0.46))  # fmt: skip
    print(f"wrote {args.out}: {args.duration:.0f} s, lidars off their calibrated poses by the stated uncertainty")


if __name__ == "__main__":
    main()

"""Marker detection error against the emulated truth, and the detector's speed.

    python benchmarks/bench_detection.py [--scans N]

For each lidar of the paper's lab, scans are simulated from a cluttered scene (a walking
person, a chair leg) with per-sample noise drawn inside (e_a, e_r). Printed: in how many of
the scans that hit the bar a detection lies within the bounds the noise and the bar radius
imply (e_a + asin(R / (D - R)) in bearing, [-e_r, e_r + R] in range, at the detection's own
time), the largest errors of those, the candidates per scan, and the median time of
``detect_bars`` against the median time of simulating the scan (same process). Misses are
the bar within the detector's resolution of clutter (see ``hilloc.perception.bar_detector``).
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from hilloc.perception.bar_detector import BackgroundModel, DetectorConfig, detect_bars
from hilloc.simulation import lab
from hilloc.simulation.scans import simulate_scan
from hilloc.simulation.scene import Scene, chair_leg, walking_person


def run(e_a: float, e_r: float, scans: int) -> None:
    scene = Scene(clutter=(walking_person((-0.3, -0.2), (0.6, -0.3)), chair_leg((0.5, -1.0))))
    config = DetectorConfig(bar_radius_m=scene.bar_radius_m, bearing_noise_rad=e_a, range_noise_m=e_r)
    radius_mm = scene.bar_radius_m * 1000
    print(f"noise bounds e_a = {math.degrees(e_a):.2f} deg, e_r = {e_r * 1000:.0f} mm, bar radius {radius_mm:.0f} mm")
    for lidar, pose in enumerate(lab.LIDAR_POSES):
        rng = np.random.default_rng(lidar)
        background = BackgroundModel(config.bins)
        for t in np.linspace(0.0, 60.0, 30):
            background.learn(simulate_scan(scene, "l", pose, float(t), rng, e_a, e_r)[0])
        hit = found = 0
        worst_b = worst_r = bound_b = 0.0
        sim_times, det_times, counts = [], [], []
        for t in np.linspace(61.0, 61.0 + scans * 0.7, scans):
            t0 = time.perf_counter()
            scan, hits = simulate_scan(scene, "l", pose, float(t), rng, e_a, e_r)
            t1 = time.perf_counter()
            detections = detect_bars(scan, background, config)
            t2 = time.perf_counter()
            sim_times.append(t1 - t0)
            det_times.append(t2 - t1)
            counts.append(len(detections))
            if not hits.any():
                continue
            hit += 1
            best = None
            for d in detections:
                bx, by = scene.bar_centre(d.time_s)
                rng_true = math.hypot(bx - pose.x, by - pose.y)
                bearing_true = math.atan2(by - pose.y, bx - pose.x) - pose.heading
                err_b = abs(math.remainder(d.bearing_rad - bearing_true, 2 * math.pi))
                err_r = d.range_m - rng_true
                bound = e_a + math.asin(scene.bar_radius_m / (rng_true - scene.bar_radius_m))
                if err_b <= bound and -e_r <= err_r <= e_r + scene.bar_radius_m:
                    best = (err_b, err_r, bound)
                    break
            if best:
                found += 1
                worst_b, worst_r, bound_b = max(worst_b, best[0]), max(worst_r, abs(best[1])), max(bound_b, best[2])
        print(
            f"  lidar {lidar + 1}: bar found in {found}/{hit} scans that hit it; max error bearing "
            f"{math.degrees(worst_b):.2f} deg (bound {math.degrees(bound_b):.2f}), range {worst_r * 1000:.1f} mm "
            f"(bound {1000 * (e_r + scene.bar_radius_m):.0f}); candidates per scan median {np.median(counts):.0f}, "
            f"max {max(counts)}; detect {1e3 * np.median(det_times):.2f} ms/scan "
            f"(x{np.median(det_times) / np.median(sim_times):.2f} of simulating it)"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scans", type=int, default=120)
    args = parser.parse_args()
    run(math.radians(1.0), 0.02, args.scans)
    run(lab.BEARING_BOUND_RAD, lab.RANGE_BOUND_M, args.scans)


if __name__ == "__main__":
    main()

"""Adversarial sweep of the sector-wise streaming fold (review 6; run by hand, not in CI).

    python benchmarks/review6_sweep.py --runs 200 [--seed 0] [--revolutions 24]

Each run is one random lab scene streamed through ``LabPipeline.stream`` and, the same
revolutions, through ``LabPipeline.process`` (scan-wise): the robot on a path at v_max, a chair
leg placed next to the bar's bearing from one lidar (a candidate inside that lidar's sector of
the marker; never hiding the bar nor within its reach, so that the scan-wise assumption holds),
and one adversarial corner per run:

- angle noise of each sample: uniform in the bound, alternating +-bound (the largest back-and-
  forth jitter), or a pattern with runs of near-equal angles and steps back inside the bound;
- revolution length: 5.0, 5.5 or 6.2 turns per second (sample count per turn changes);
- sectors of 1 sample, mixed (7, 13, 4, 21), or a whole turn and more in one;
- stretches with no return (samples left out for up to 40 ms, under the break threshold, where
  no object is);
- lidar1's sectors delivered late (0.3 s) with a remote clock bound.

Every fold is decided exactly (``exact_oracle.contains`` on the float vertices): a fold that is
ok must hold the bar at its time. Prints runs, folds, unsound folds (ok and truth outside),
empty sets, and the scan-wise figures on the same revolutions (``scan_unswept``: scans not folded
in, no window of them holding a pass over the marker: review 9).
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from hilloc.config import load_calibration, load_hardware  # noqa: E402
from hilloc.frames import LidarScan  # noqa: E402
from hilloc.live.pipeline import LabPipeline  # noqa: E402
from hilloc.perception.bar_detector import DetectorConfig  # noqa: E402
from hilloc.simulation import lab  # noqa: E402
from hilloc.simulation.scans import beam_direction  # noqa: E402
from hilloc.simulation.scene import Cylinder, Scene, lissajous  # noqa: E402
from hilloc.simulation.world import Pose2D  # noqa: E402

from exact_oracle import contains  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
E_A, E_R = math.radians(1.0), 0.02
BEARING_BOUND, RANGE_BOUND = math.radians(4.0), 0.05
V_MAX = 0.3
OFFSETS = (0.0, 0.061, 0.122)


def revolution(scene, i, t0, rng, hz, noise, holes):
    """One revolution of lidar i from t0 with the run's noise mode and no-return stretches."""
    pose = lab.LIDAR_POSES[i]
    n = int(round(1.0 / (hz * 500e-6)))
    times = t0 + 500e-6 * np.arange(n)
    angles, ranges, kept = [], [], []
    hole_until = -1.0
    for k, t in enumerate(times.tolist()):
        direction = beam_direction(t, hz)
        r = scene.ray_cast((pose.x, pose.y), pose.heading + direction, t)
        if not math.isfinite(r):
            continue
        if holes and t < hole_until:
            continue
        if holes and rng.random() < 0.002:
            length = rng.uniform(0.005, 0.04)  # no return for up to 40 ms, where no object is
            if not _near_object(scene, pose, direction, t, 2 * math.pi * hz * length + 0.2):
                hole_until = t + length
                continue
        if noise == "uniform":
            e = rng.uniform(-E_A, E_A)
        elif noise == "alternate":
            e = E_A if k % 2 else -E_A
        else:  # a jitter pattern with runs of near-equal angles and steps back, within the bound
            e = E_A * math.sin(k * 0.9) if k % 5 else -E_A
        angles.append(math.remainder(direction + e, 2 * math.pi))
        ranges.append(max(0.0, r + rng.uniform(-E_R, E_R)))
        kept.append(t)
    return LidarScan(f"lidar{i + 1}", "sim", kept[0], kept[-1], kept[0], np.array(angles), np.array(ranges),
                     np.full(len(angles), 47, dtype=np.uint8), np.array(kept))  # fmt: skip


def _near_object(scene, pose, direction, t, within_rad):
    """Whether a cylinder is within ``within_rad`` of the beam, either way (no hole is cut over an
    object)."""
    for x, y, _ in scene.cylinders(t):
        bearing = math.atan2(y - pose.y, x - pose.x) - pose.heading
        if abs(math.remainder(bearing - direction, 2 * math.pi)) < within_rad:
            return True
    return False


def _valid(path, leg, until_s):
    """The bar at least 0.4 m from every lidar (the bearing bound's premise), 0.3 m from the leg
    (never one cluster), and the leg never in front of it within 10 deg (never hiding it)."""
    for t in np.arange(0.0, until_s + 0.5, 0.01).tolist():
        p = path(t)
        if math.hypot(p.x - leg[0], p.y - leg[1]) < 0.3:
            return False
        for pose in lab.LIDAR_POSES:
            d_bar, d_leg = math.hypot(p.x - pose.x, p.y - pose.y), math.hypot(leg[0] - pose.x, leg[1] - pose.y)
            if d_bar < 0.4:
                return False
            to_bar, to_leg = math.atan2(p.y - pose.y, p.x - pose.x), math.atan2(leg[1] - pose.y, leg[0] - pose.x)
            apart = math.remainder(to_bar - to_leg, 2 * math.pi)
            if d_leg < d_bar and abs(apart) < math.radians(10.0):
                return False
    return True


def sectors(scan, sizes):
    k, start, n = 0, 0, len(scan)
    while start < n:
        end = min(n, start + sizes[k % len(sizes)])
        yield replace(scan, angles_rad=scan.angles_rad[start:end], ranges_m=scan.ranges_m[start:end],
                      quality=scan.quality[start:end], sample_times_s=scan.sample_times_s[start:end],
                      t_start_s=float(scan.sample_times_s[start]), t_end_s=float(scan.sample_times_s[end - 1]),
                      ends_revolution=end == n)  # fmt: skip
        k, start = k + 1, end


def one_run(run_seed, revolutions, hardware, calibration):
    rng = np.random.default_rng(run_seed)
    noise = ["uniform", "alternate", "stall"][run_seed % 3]
    hz = [5.0, 5.5, 6.2][(run_seed // 3) % 3]
    sizes = [(1,), (7, 13, 4, 21), (500,)][(run_seed // 9) % 3]
    holes = bool((run_seed // 27) % 2)
    late = (run_seed // 54) % 2 == 1
    period = 1.0 / hz
    arrive = 1.0
    for _ in range(1000):  # a scene where the scan-wise assumption holds: the bar never hidden or merged
        centre = (rng.uniform(-0.6, 0.9), rng.uniform(-1.2, 0.0))
        path = lissajous(centre, (0.3, 0.2), V_MAX, period_s=float(rng.uniform(6.0, 20.0)))
        pose = lab.LIDAR_POSES[int(rng.integers(0, 3))]
        p = path(arrive + float(rng.uniform(1.0, revolutions * period)))
        bearing = math.atan2(p.y - pose.y, p.x - pose.x) + math.radians(rng.uniform(2.0, 8.0)) * rng.choice([-1, 1])
        reach = max(0.3, math.hypot(p.x - pose.x, p.y - pose.y) + rng.choice([-1, 1]) * rng.uniform(0.15, 0.8))
        leg = (pose.x + reach * math.cos(bearing), pose.y + reach * math.sin(bearing))
        if _valid(path, leg, revolutions * period):
            break

    def robot(t):
        return path(t) if t >= arrive else Pose2D(50.0, 50.0, 0.0)

    scene = Scene(robot=robot, clutter=(Cylinder(0.015, lambda t: Pose2D(*leg, 0.0) if t >= arrive
                                                 else Pose2D(60.0, 60.0, 0.0)),))  # fmt: skip
    scans = sorted((revolution(scene, j, k * period + OFFSETS[j], rng, hz, noise, holes)
                    for k in range(revolutions) for j in range(3)), key=lambda s: s.t_end_s)  # fmt: skip
    detector = DetectorConfig(bar_radius_m=scene.bar_radius_m, bearing_noise_rad=E_A, range_noise_m=E_R)
    out = {"folds": 0, "unsound": 0, "empty": 0, "scan_steps": 0, "scan_unsound": 0, "scan_empty": 0, "scan_unswept": 0}
    scan_wise = LabPipeline(hardware, calibration, detector)
    for scan in scans:
        r = scan_wise.process(scan)
        if r is None:
            continue
        out["scan_steps"] += 1
        if not r.status.ok:
            out["scan_empty"] += 1
        elif not contains(r.state.markers[0], scene.bar_centre(r.time_s)):
            out["scan_unsound"] += 1
    out["scan_unswept"] = scan_wise.unswept_scans
    sector_wise = LabPipeline(hardware, calibration, detector)
    parts = []
    for s in scans:
        for part in sectors(s, sizes):
            if late and part.lidar_id == "lidar1":
                parts.append((part.t_end_s + 0.3, replace(part, time_bound_s=0.05)))
            else:
                parts.append((part.t_end_s, part))
    parts.sort(key=lambda x: x[0])
    for _, part in parts:
        r = sector_wise.stream(part)
        if r is None:
            continue
        out["folds"] += 1
        if not r.status.ok:
            out["empty"] += 1
        elif not contains(r.state.markers[0], scene.bar_centre(r.time_s)):
            out["unsound"] += 1
    return (noise, hz, sizes, holes, late), out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=108)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--revolutions", type=int, default=24)
    args = parser.parse_args()
    hardware = load_hardware(ROOT / "hardware/lab.toml")
    calibration = load_calibration(ROOT / "calibration/lab.toml", hardware)
    calibration = replace(calibration, max_speed_mps=V_MAX, lidars=tuple(
        replace(c, bearing_bound_rad=BEARING_BOUND, range_bound_m=RANGE_BOUND) for c in calibration.lidars))
    totals: dict[str, int] = {}
    bad_runs = []
    for k in range(args.runs):
        corner, out = one_run(args.seed + k, args.revolutions, hardware, calibration)
        for key, value in out.items():
            totals[key] = totals.get(key, 0) + value
        if out["unsound"] or out["empty"]:
            bad_runs.append((args.seed + k, corner, out))
    print(f"runs {args.runs}  " + "  ".join(f"{k} {v}" for k, v in totals.items()))
    for seed, corner, out in bad_runs[:20]:
        print("  seed", seed, corner, out)
    return 1 if totals["unsound"] else 0


if __name__ == "__main__":
    raise SystemExit(main())

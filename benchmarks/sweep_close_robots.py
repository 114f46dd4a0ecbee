"""Robots close together through the real detector on simulated scans (review 7): how often the
several-robot assumption ("every robot's bar is among a scan's detections, within its bounds")
breaks when robots drive side by side, and whether any set reported ok misses its robot's truth
while the assumption held for every scan so far (that would be unsound). Containment is decided
exactly (``exact_oracle.contains``)::

    PYTHONPATH=. python benchmarks/sweep_close_robots.py --seeds 10 --noise-deg 1 --noise-m 0.02
"""

from __future__ import annotations

import argparse
import itertools
import math
import random
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from hilloc.config import load_calibration, load_hardware  # noqa: E402
from hilloc.live.multi_robot import MultiRobotPipeline  # noqa: E402
from hilloc.simulation.scans import simulate_scan  # noqa: E402
from hilloc.simulation.scene import Scene  # noqa: E402
from hilloc.simulation.world import Pose2D  # noqa: E402

from exact_oracle import contains  # noqa: E402

ROBOTS = 3


def side_by_side(start, velocity, appear_s: float = 2.0):
    """A straight drive from ``start`` at ``velocity``; before ``appear_s`` parked out of sight
    (behind the walls) while the lidars learn the background, then driven in from ``start``."""

    def at(t: float) -> Pose2D:
        if t < appear_s:
            return Pose2D(start[0] + 20.0, 20.0, 0.0)
        return Pose2D(start[0] + velocity[0] * (t - appear_s), start[1] + velocity[1] * (t - appear_s), 0.0)

    return at


def assumption_held(detections, bars_at, lidar) -> bool:
    """Whether the robots' bars can be given distinct detections, each within its bounds."""
    x, y, heading, e_a, e_r = lidar
    fits = []
    for bar_at in bars_at:
        row = set()
        for q, d in enumerate(detections):
            bx, by = bar_at(d.time_s)
            bearing = math.atan2(by - y, bx - x) - heading
            if (abs(math.remainder(d.bearing_rad - bearing, 2 * math.pi)) <= e_a
                    and abs(d.range_m - math.hypot(bx - x, by - y)) <= e_r):  # fmt: skip
                row.add(q)
        fits.append(row)
    return any(all(q in fits[r] for r, q in enumerate(pick))
               for pick in itertools.permutations(range(len(detections)), len(bars_at)))  # fmt: skip


def run(seed: int, gap_m: float, noise_rad: float, noise_m: float, seconds: float) -> dict:
    rng = random.Random(seed)
    text = (ROOT / "hardware" / "lab.toml").read_text()
    for k in range(ROBOTS):
        text += f'\n[[robots]]\nname = "r{k}"\nradius_m = 0.12\nmax_speed_mps = 0.1\n'
    hardware = load_hardware(ROOT / "hardware" / "lab.toml", text)
    calibration = load_calibration(ROOT / "calibration" / "lab.toml", hardware)
    pipeline = MultiRobotPipeline(hardware, calibration)
    cx, cy, a = rng.uniform(-0.6, 0.8), rng.uniform(-1.8, 0.2), rng.uniform(-math.pi, math.pi)
    velocity = (0.09 * math.cos(a), 0.09 * math.sin(a))
    normal = (-math.sin(a), math.cos(a))
    paths = [side_by_side((cx + k * gap_m * normal[0] - 5 * velocity[0], cy + k * gap_m * normal[1] - 5 * velocity[1]),
                          velocity) for k in range(ROBOTS)]  # fmt: skip
    bars = [lambda t, p=p: (p(t).x, p(t).y) for p in paths]
    scene = Scene(robot=paths[0], others=tuple(paths[1:]))
    noise = np.random.default_rng(seed)
    counts = dict(steps=0, broken=0, empty=0, empty_unbroken=0, outside=0, outside_unbroken=0)
    broken_before = False
    t, k = 0.0, 0
    while t < seconds:
        h = hardware.lidars[k % 3]
        c = calibration.lidar(h.lidar_id)
        scan, _ = simulate_scan(scene, h.lidar_id, Pose2D(c.x_m, c.y_m, c.heading_rad), t, noise, noise_rad, noise_m)
        result = pipeline.process(scan)
        k, t = k + 1, t + 0.2 / 3
        if result is None:
            continue
        counts["steps"] += 1
        lidar = (c.x_m, c.y_m, c.heading_rad, c.bearing_bound_rad, c.range_bound_m)
        if not assumption_held(result.detections, bars, lidar):
            counts["broken"] += 1
            broken_before = True
        if not result.status.ok:
            counts["empty"] += 1
            counts["empty_unbroken"] += not broken_before
            continue
        for r, bar in enumerate(bars):
            if not contains(result.state.markers[r], bar(result.time_s)):
                counts["outside"] += 1
                counts["outside_unbroken"] += not broken_before
    return counts


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--seconds", type=float, default=12.0)
    parser.add_argument("--noise-deg", type=float, default=1.0, help="bearing noise drawn (inside the 8.05 deg bound)")
    parser.add_argument("--noise-m", type=float, default=0.02, help="range noise drawn (inside the 0.073 m bound)")
    args = parser.parse_args()
    bad = 0
    for gap in (0.25, 0.3, 0.4, 0.6, 1.0):
        total = dict(steps=0, broken=0, empty=0, empty_unbroken=0, outside=0, outside_unbroken=0)
        for seed in range(args.seeds):
            for key, value in run(seed, gap, math.radians(args.noise_deg), args.noise_m, args.seconds).items():
                total[key] += value
        bad += total["outside_unbroken"] + total["empty_unbroken"]
        print(f"bars {gap} m apart: {total['steps']} steps, assumption broken in {total['broken']}, "
              f"{total['empty']} reported (no feasible matching or an empty set; {total['empty_unbroken']} before any "
              f"break), {total['outside']} robot-steps outside a set reported ok ({total['outside_unbroken']} before "
              f"any break)")  # fmt: skip
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Adversarial sweep of the several-robot fold (review 7): every noise inside its bound, every
stated assumption kept, and each robot's set checked against its own truth exactly.

Robots close together (bars within each other's bounds), each at its own v_max (and moving at
it), random turns; every lidar sees every bar in every scan (``all_markers_detected``) plus
clutter near the robots; the noise of bearing and range up to its bound (often at it); the
detections of a scan spread over a revolution; clock bounds b with the stamps off by up to b;
batches delivered late and out of order (late fold-ins); the lidars' true poses anywhere in
their calibrated uncertainty. A step that reports an empty set, or a set reported ok that
misses its robot's truth (``exact_oracle.contains``: rationals on the float vertices), is a
failure::

    PYTHONPATH=. python benchmarks/sweep_multi_robot_soundness.py --runs 30 --seconds 20 [--start-boxes]
"""

from __future__ import annotations

import argparse
import math
import random
import sys
from fractions import Fraction as F
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from hilloc.config import load_calibration, load_hardware  # noqa: E402
from hilloc.live.multi_robot import MultiRobotPipeline  # noqa: E402
from hilloc.perception.bar_detector import BarDetection  # noqa: E402

from exact_oracle import contains  # noqa: E402

SPEEDS = (0.1, 0.3, 0.05)
INSIDE = 1 - 1e-6  # noise and clock errors up to this fraction of their bounds


class Path2D:
    """Piecewise constant-velocity motion, exact in rationals, turning every ``turn_s``."""

    def __init__(self, rng: random.Random, start, speed: float, turn_s: float, until_s: float, box) -> None:
        self.segments = []
        t, p = F(0), (F(start[0]), F(start[1]))
        while t <= until_s + 1:
            a = rng.uniform(-math.pi, math.pi)
            s = speed * (1 - 1e-9) * (1.0 if rng.random() < 0.7 else rng.random())
            v = (F(s * math.cos(a)), F(s * math.sin(a)))
            end = (p[0] + v[0] * F(turn_s), p[1] + v[1] * F(turn_s))
            if not (box[0] < end[0] < box[2] and box[1] < end[1] < box[3]):
                v = (-v[0], -v[1])
                end = (p[0] + v[0] * F(turn_s), p[1] + v[1] * F(turn_s))
            self.segments.append((t, p, v))
            t, p = t + F(turn_s), end

    def at(self, t: float):
        t = F(t)
        for t0, p, v in reversed(self.segments):
            if t >= t0:
                return (p[0] + v[0] * (t - t0), p[1] + v[1] * (t - t0))
        t0, p, v = self.segments[0]
        return (p[0] + v[0] * (t - t0), p[1] + v[1] * (t - t0))


def run(seed: int, seconds: float, start_boxes: bool) -> tuple[int, int, list[float], list[str]]:
    """``start_boxes``: each robot starts from a 0.2 m box around its start (else the field)."""
    rng = random.Random(seed)
    base = load_hardware(ROOT / "hardware" / "lab.toml")
    text = (ROOT / "hardware" / "lab.toml").read_text()
    centre = (rng.uniform(-0.8, 0.8), rng.uniform(-1.6, 0.0))
    box = (centre[0] - 0.6, centre[1] - 0.6, centre[0] + 0.6, centre[1] + 0.6)
    starts = [(centre[0] + rng.uniform(-0.25, 0.25), centre[1] + rng.uniform(-0.25, 0.25)) for _ in SPEEDS]
    for k, (speed, (x, y)) in enumerate(zip(SPEEDS, starts, strict=True)):
        text += f'\n[[robots]]\nname = "r{k}"\nradius_m = 0.12\nmax_speed_mps = {speed}\n'
        text += f"start = [{x - 0.1!r}, {y - 0.1!r}, {x + 0.1!r}, {y + 0.1!r}]\n" if start_boxes else ""
    hardware = load_hardware(base.path, text)
    calibration = load_calibration(ROOT / "calibration" / "lab.toml", hardware)
    pipeline = MultiRobotPipeline(hardware, calibration, max_lag_s=1.0)
    paths = [Path2D(rng, start, speed, rng.choice((0.3, 1.0, 3.0)), seconds, box)
             for speed, start in zip(SPEEDS, starts, strict=True)]  # fmt: skip
    poses = []
    for h in hardware.lidars:
        c = calibration.lidar(h.lidar_id)
        u, w = c.position_uncertainty_m * INSIDE, c.heading_uncertainty_rad * INSIDE
        poses.append((h.lidar_id, c.x_m + rng.uniform(-u, u), c.y_m + rng.uniform(-u, u),
                      c.heading_rad + rng.uniform(-w, w), c.bearing_bound_rad * INSIDE, c.range_bound_m * INSIDE))
    batches = []
    period = 1 / 7
    for k, (lidar_id, lx, ly, heading, e_a, e_r) in enumerate(poses):
        b = rng.choice((0.0, 0.001, 0.005))
        t = 0.2 + period * k / 3
        while t < seconds:
            found = []
            for path in paths:
                true_time = t - rng.uniform(0, period)
                stamp = true_time + rng.uniform(-b, b) * INSIDE if b else true_time
                x, y = (float(c) for c in path.at(true_time))
                na = rng.choice((-1, 1)) * e_a if rng.random() < 0.3 else rng.uniform(-e_a, e_a)
                nr = rng.choice((-1, 1)) * e_r if rng.random() < 0.3 else rng.uniform(-e_r, e_r)
                bearing = math.atan2(y - ly, x - lx) - heading + na
                found.append(BarDetection(lidar_id, bearing, max(0.0, math.hypot(x - lx, y - ly) + nr), stamp, 4,
                                          time_bound_s=b))  # fmt: skip
            for _ in range(rng.choice((0, 0, 1, 2))):
                x, y = (float(c) for c in rng.choice(paths).at(t))
                x, y = x + rng.uniform(-0.3, 0.3), y + rng.uniform(-0.3, 0.3)
                found.append(BarDetection(lidar_id, math.atan2(y - ly, x - lx) - heading, math.hypot(x - lx, y - ly),
                                          t - rng.uniform(0, period), 4, time_bound_s=b))  # fmt: skip
            rng.shuffle(found)
            batches.append((t + rng.uniform(0, 0.3), lidar_id, found))
            t += period
    batches.sort(key=lambda item: item[0])
    checks, areas, failures = 0, [], []
    for _, lidar_id, found in batches:
        result = pipeline.fold(lidar_id, found)
        if result is None:
            continue
        if not result.status.ok:
            failures.append(f"seed {seed} step {result.step}: {result.status.emptied}: {result.status.cause}")
            continue
        for r, path in enumerate(paths):
            checks += 1
            areas.append(result.state.markers[r].area)
            if not contains(result.state.markers[r], path.at(result.time_s)):
                failures.append(f"seed {seed} step {result.step}: robot r{r} outside its set at {result.time_s}")
    return checks, pipeline.late_updates, areas, failures


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=20)
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--start-boxes", action="store_true", help="robots start from boxes around them")
    args = parser.parse_args()
    total, late, all_areas, failed = 0, 0, [], []
    for k in range(args.runs):
        checks, late_updates, areas, failures = run(args.seed + k, args.seconds, args.start_boxes)
        total, late = total + checks, late + late_updates
        all_areas += areas
        failed += failures
    all_areas.sort()
    median = all_areas[len(all_areas) // 2] if all_areas else math.nan
    p90 = all_areas[int(0.9 * len(all_areas))] if all_areas else math.nan
    print(f"{args.runs} runs of {args.seconds} s: {total} robot-steps checked exactly, {late} late fold-ins, "
          f"set area median {median:.4f} m2, p90 {p90:.4f} m2; {len(failed)} failures")  # fmt: skip
    for line in failed[:20]:
        print(line)
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Cost of tracking several robots at once: 1, 2, 4, 8 robots at 3 and 12 lidars (run by hand).

    python benchmarks/bench_scaling_robots.py [--steps 300] [--seed 0]

``MultiRobotTracker`` (hilloc/estimators/multi_robot.py), fed one lidar's detections per
step (every robot's bar, bounded noise at 0.8 of the bounds, one clutter detection,
shuffled), the lidars taking turns, a step every 0.2 s / number of lidars. 3 lidars: the
paper's lab poses; 12: a ring of radius 3 m around the field's centre, facing inwards.
Robots drive independent closed paths 0.7 m apart on a grid, each starting from a box of
+-0.4 m around its start. Per step (predict + update): median and p99, and the ratio to the
single-robot ``SetTheoreticLocalizer`` on robot 0's bar and one clutter detection (sensor
sets held fixed, as in the tracker) in the same process. Containment of every
robot in its set at every step is counted (float test; the exact one is in the tests).
"""

from __future__ import annotations

import argparse
import math
import random
import time

import numpy as np

from hilloc.estimators import (
    Detection,
    LocalizerConfig,
    OmnidirectionalMotion,
    RobotGeometry,
    SensorModel,
    SensorState,
    SetTheoreticLocalizer,
)
from hilloc.estimators.multi_robot import Body, MultiRobotTracker
from hilloc.geometry import Arc, ConvexPolygon
from hilloc.simulation import lab
from hilloc.simulation.world import Pose2D

E_A, E_R = lab.BEARING_BOUND_RAD, lab.RANGE_BOUND_M


def lidar_poses(n: int) -> tuple[Pose2D, ...]:
    if n == 3:
        return lab.LIDAR_POSES
    cx, cy = 0.16, -0.76
    return tuple(Pose2D(cx + 3 * math.cos(2 * math.pi * k / n), cy + 3 * math.sin(2 * math.pi * k / n),
                        2 * math.pi * k / n + math.pi) for k in range(n))  # fmt: skip


def sensor_states(poses) -> list[SensorState]:
    u = lab.POSITION_UNCERTAINTY_M
    return [SensorState(ConvexPolygon.box(p.x - u, p.y - u, p.x + u, p.y + u),
                        Arc.around(p.heading, lab.HEADING_UNCERTAINTY_RAD)) for p in poses]  # fmt: skip


def paths(n_robots: int):
    out = []
    for k in range(n_robots):
        cx, cy = -1.0 + 0.7 * (k % 4), -1.6 + 1.0 * (k // 4)
        w = 2 * math.pi / (40.0 + 5 * k)
        out.append((lambda t, cx=cx, cy=cy, w=w, k=k: (cx + 0.2 * math.sin(w * t + k),
                                                        cy + 0.1 * math.sin(2 * w * t + k)), 0.21 * w))  # fmt: skip
    return out


def detect(truths, lidar: Pose2D, rng: random.Random) -> list[Detection]:
    out = []
    for x, y in truths:
        dx, dy = x - lidar.x, y - lidar.y
        out.append(Detection(math.atan2(dy, dx) - lidar.heading + rng.uniform(-0.8, 0.8) * E_A,
                             math.hypot(dx, dy) + rng.uniform(-0.8, 0.8) * E_R))  # fmt: skip
    out.append(Detection(rng.uniform(-math.pi, math.pi), rng.uniform(0.3, 5.0)))
    rng.shuffle(out)
    return out


def run(n_robots: int, n_lidars: int, steps: int, seed: int) -> tuple[np.ndarray, np.ndarray, int, int]:
    rng = random.Random(seed)
    poses = lidar_poses(n_lidars)
    sensors = sensor_states(poses)
    models = [SensorModel(E_A, E_R, clutter=True, all_markers_detected=True)] * n_lidars
    robots = paths(n_robots)
    starts = [at(0.0) for at, _ in robots]
    boxes = [ConvexPolygon.box(x - 0.4, y - 0.4, x + 0.4, y + 0.4) for x, y in starts]
    tracker = MultiRobotTracker(boxes, [Body(f"r{k}", v, 0.12) for k, (_, v) in enumerate(robots)], sensors, models)
    fixed = LocalizerConfig(update_sensors=False)
    single = SetTheoreticLocalizer([boxes[0]], sensors, models, RobotGeometry(((0.0, 0.0),), 0.12),
                                   OmnidirectionalMotion(robots[0][1]), fixed)  # fmt: skip
    dt = lab.SCAN_PERIOD_S / n_lidars
    times, baseline = [], []
    inside = checks = 0
    t = 0.0
    for step in range(steps):
        t += dt
        i = step % n_lidars
        truths = [at(t) for at, _ in robots]
        dets = detect(truths, poses[i], rng)
        t0 = time.perf_counter()
        tracker.predict(dt)
        status = tracker.update({i: dets})
        times.append(time.perf_counter() - t0)
        own = detect(truths[:1], poses[i], rng)  # robot 0's bar and one clutter detection
        t0 = time.perf_counter()
        single.predict(dt)
        single.update({i: own})
        baseline.append(time.perf_counter() - t0)
        if status.ok:
            checks += n_robots
            inside += sum(p.contains(xy) for p, xy in zip(tracker.state.markers, truths, strict=True))
    return np.array(times) * 1e3, np.array(baseline) * 1e3, inside, checks


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    print("| lidars | robots | step median | p99 | ratio to one robot (localizer) | contained |")
    print("| --- | --- | --- | --- | --- | --- |")
    for n_lidars in (3, 12):
        for n_robots in (1, 2, 4, 8):
            t, base, inside, checks = run(n_robots, n_lidars, args.steps, args.seed)
            print(f"| {n_lidars} | {n_robots} | {np.median(t):.2f} ms | {np.percentile(t, 99):.2f} ms | "
                  f"{np.median(t) / np.median(base):.2f} | {inside}/{checks} |")  # fmt: skip


if __name__ == "__main__":
    main()

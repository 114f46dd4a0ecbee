"""How the set-theoretic step's cost grows with the work (run by hand; figures in docs/results.md).

    python benchmarks/bench_scaling.py [--steps 40] [--figure docs/figures/scaling.png]

A 6 m x 6 m field watched by N angle+range lidars evenly on a circle of radius 4 m round it
(e_a = 1 deg, e_r = 2 cm, poses known to +-1 cm and +-0.5 deg), the robot wandering in its
middle 2 m x 2 m at up to 0.3 m/s; one step = predict by 0.1 s + update with every lidar's
detections of that instant. Three sweeps, the others held at (3 lidars, 1 marker, no clutter):

- lidars: 1, 3, 6, 12, 24;
- identical markers: 1, 2, 4, 8, 16, evenly on a circle of radius 0.25 m on the robot,
  every lidar detecting every marker, latent correspondence (heading unknown);
- clutter detections per lidar scan: 0, 2, 8, 32, uniform over the field (the sensor model
  then has clutter and "every marker among the detections").

Each point: median and p99 of the timed steps, after warm-up steps from the whole field.
The exponent is the least-squares slope of log(median) against log(n) (clutter: against
log(1 + n), the bar being one detection of every scan); the linear fit a + b n is printed
too (b: the marginal cost of one more lidar, marker or clutter detection). Baseline in the same process, for
the ratios: the 3-lidar, 1-marker, no-clutter point.
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np

from hilloc.estimators import (
    Detection,
    OmnidirectionalMotion,
    RobotGeometry,
    SensorModel,
    SensorState,
    SetTheoreticLocalizer,
)
from hilloc.geometry import Arc, ConvexPolygon
from hilloc.simulation.world import Pose2D, detect, omni_walk

HALF_FIELD_M, RING_M, DT_S, SPEED_MPS = 3.0, 4.0, 0.1, 0.3
E_A, E_R = math.radians(1.0), 0.02
LIDARS, MARKERS, CLUTTER = (1, 3, 6, 12, 24), (1, 2, 4, 8, 16), (0, 2, 8, 32)


def lidar_poses(n: int) -> list[Pose2D]:
    """n lidars on the ring, each facing the field's centre (a quarter turn apart for n = 1..3)."""
    out = []
    for k in range(n):
        a = 2 * math.pi * k / n + 0.3
        out.append(Pose2D(RING_M * math.cos(a), RING_M * math.sin(a), a + math.pi))
    return out


def marker_offsets(m: int) -> tuple[tuple[float, float], ...]:
    if m == 1:
        return ((0.0, 0.0),)
    return tuple((0.25 * math.cos(2 * math.pi * k / m), 0.25 * math.sin(2 * math.pi * k / m)) for k in range(m))


def step_times(lidars: int, markers: int, clutter: int, steps: int, warmup: int = 12, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    poses = lidar_poses(lidars)
    offsets = marker_offsets(markers)
    field = ConvexPolygon.box(-HALF_FIELD_M, -HALF_FIELD_M, HALF_FIELD_M, HALF_FIELD_M)
    u, w = 0.01, math.radians(0.5)
    sensors = [SensorState(ConvexPolygon.box(p.x - u, p.y - u, p.x + u, p.y + u), Arc.around(p.heading, w))
               for p in poses]  # fmt: skip
    model = SensorModel(E_A, E_R, clutter=clutter > 0, all_markers_detected=clutter > 0)
    loc = SetTheoreticLocalizer(
        markers=[field] * markers, sensors=sensors, models=[model] * lidars,
        geometry=RobotGeometry(offsets, 0.3), motion=OmnidirectionalMotion(SPEED_MPS),
    )  # fmt: skip
    path = omni_walk((0.0, 0.0), warmup + steps, DT_S, SPEED_MPS, (-1.0, -1.0, 1.0, 1.0), rng)
    times = []
    for k in range(1, warmup + steps + 1):
        centre = path[k]
        dets = {}
        for i, pose in enumerate(poses):
            seen = [detect(pose, (centre[0] + dx, centre[1] + dy), E_A, E_R, rng) for dx, dy in offsets]
            for _ in range(clutter):
                x, y = rng.uniform(-HALF_FIELD_M, HALF_FIELD_M, 2)
                seen.append(Detection(math.remainder(math.atan2(y - pose.y, x - pose.x) - pose.heading, 2 * math.pi),
                                      math.hypot(x - pose.x, y - pose.y)))  # fmt: skip
            rng.shuffle(seen)
            dets[i] = seen
        t0 = time.perf_counter()
        loc.predict(DT_S)
        status = loc.update(dets)
        elapsed = time.perf_counter() - t0
        assert status.ok, status
        if k > warmup:
            times.append(elapsed)
    return np.array(times)


def exponent(ns: list[float], medians: list[float]) -> float:
    return float(np.polyfit(np.log(ns), np.log(medians), 1)[0])


def sweep(name: str, values, run, steps: int, base: float, log_of) -> tuple[list[float], float]:
    medians = []
    print(f"\n{name:<18} {'median ms':>10} {'p99 ms':>10} {'x baseline':>11}")
    for n in values:
        t = run(n, steps)
        medians.append(float(np.median(t)))
        print(f"{n:<18} {1e3 * np.median(t):10.3f} {1e3 * np.percentile(t, 99):10.3f} {np.median(t) / base:11.2f}")
    slope = exponent([log_of(n) for n in values], medians)
    fixed, per_item = np.polyfit(np.array(values, dtype=float), np.array(medians), 1)[::-1]
    print(f"measured exponent: {slope:.2f}; linear fit: {1e3 * fixed:.3f} ms + {1e6 * per_item:.1f} us per unit")
    return medians, slope


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=40)
    parser.add_argument("--figure", default=None, help="write the log-log figure (PNG) here")
    args = parser.parse_args()
    base = float(np.median(step_times(3, 1, 0, args.steps)))
    print(f"baseline (3 lidars, 1 marker, no clutter): median {1e3 * base:.3f} ms per step")
    results = {
        "lidars": (LIDARS, *sweep("lidars", LIDARS, lambda n, s: step_times(n, 1, 0, s), args.steps, base, float)),
        "identical markers": (MARKERS, *sweep("identical markers", MARKERS,
                                             lambda n, s: step_times(3, n, 0, max(8, s // n)), args.steps, base,
                                             float)),
        "clutter per scan": (CLUTTER, *sweep("clutter per scan", CLUTTER, lambda n, s: step_times(3, 1, n, s),
                                            args.steps, base, lambda n: 1.0 + n)),
    }  # fmt: skip
    if args.figure:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(1, 3, figsize=(12, 3.8))
        for ax, (name, (values, medians, slope)) in zip(axes, results.items(), strict=True):
            xs = [1.0 + v for v in values] if name.startswith("clutter") else list(values)
            ax.loglog(xs, [1e3 * m for m in medians], "o-", label=f"measured, exponent {slope:.2f}")
            ax.set_xlabel("1 + clutter detections per scan" if name.startswith("clutter") else name)
            ax.set_ylabel("step median (ms)")
            ax.grid(True, which="both", alpha=0.3)
            ax.legend()
        fig.tight_layout()
        Path(args.figure).parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(args.figure, dpi=110)
        print(f"\nfigure: {args.figure}")


if __name__ == "__main__":
    main()

"""Step times and tightness of the set-theoretic localizer (run by hand; figures go in notes).

    python benchmarks/bench_localizer.py [--steps N]

Lab case (Li et al. 2023 Sec. 6.5): 3 angle+range lidars, 1 marker, sensor sets updated, one
lidar scan per step: median and p99 of predict+update. Valet case (Sec. 6): 21 angle+range
cameras (70 deg field of view, 20 m range), 4 latent markers on a 4 m x 1.8 m body. The
baseline in the same process is the same lab step with sensor sets held fixed, so the ratios
are comparable across machines. The pure-Python reference geometry (``use_kernels(False)``)
runs the lab and valet steps again in the same process, and the ratio compiled / reference
is printed. Tightness: the conservatism ratio area(computed P_1) / area(exact feasible set)
of single lab updates, the exact set found on a 1 mm grid with the
sensor position sets sampled 7 x 7 (which under-estimates the exact area, so the printed
ratio is an upper bound of the true one).
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from hilloc.estimators import LocalizerConfig
from hilloc.geometry.polygon import use_kernels
from hilloc.simulation import lab
from hilloc.simulation.vehicle import VehicleScenario, car_geometry, parking_lot_cameras
from hilloc.simulation.world import Pose2D, detect, omni_walk


def lab_times(steps: int, config: LocalizerConfig | None = None) -> np.ndarray:
    rng = np.random.default_rng(0)
    loc = lab.localizer(config=config)
    path = omni_walk((0.15, -0.65), steps, lab.SCAN_PERIOD_S, lab.MAX_SPEED_MPS, lab.DRIVE_REGION, rng)
    dets = [
        detect(lab.LIDAR_POSES[k % 3], path[k], lab.BEARING_BOUND_RAD, lab.RANGE_BOUND_M, rng) for k in range(steps + 1)
    ]
    times = []
    for k in range(1, steps + 1):
        t0 = time.perf_counter()
        loc.predict(lab.SCAN_PERIOD_S)
        status = loc.update({k % 3: [dets[k]]})
        times.append(time.perf_counter() - t0)
        assert status.ok and loc.state.markers[0].contains(path[k])
    return np.array(times[10:])


def valet_times(steps: int) -> tuple[np.ndarray, float]:
    scenario = VehicleScenario(parking_lot_cameras(), car_geometry(), Pose2D(-8.0, -8.0, 0.0), seed=1)
    loc = scenario.localizer()
    steer = math.atan(2.1 / 8.0)
    times, seen = [], []
    for _ in range(steps):
        control = scenario.step(2.0, steer)
        dets = scenario.detections()
        seen.append(len(dets))
        t0 = time.perf_counter()
        loc.predict(scenario.dt_s, control)
        status = loc.update(dets)
        times.append(time.perf_counter() - t0)
        assert status.ok and all(p.contains(m) for p, m in zip(loc.state.markers, scenario.markers(), strict=True))
    return np.array(times[5:]), float(np.mean(seen))


def exact_area(prior, sensors_xy, sensors_theta, measurements, step=1e-3) -> float:
    """Area of {p in prior : for every measurement some (l, theta) in the sensor's sets fits it}."""
    xmin, ymin, xmax, ymax = prior.bounds
    xs = np.arange(xmin, xmax, step) + step / 2
    ys = np.arange(ymin, ymax, step) + step / 2
    gx, gy = np.meshgrid(xs, ys)
    pts = np.column_stack((gx.ravel(), gy.ravel()))
    ok = prior.contains_points(pts)
    for (box, arc), (_sensor, det) in zip(zip(sensors_xy, sensors_theta, strict=True), measurements, strict=True):
        bx0, by0, bx1, by1 = box.bounds
        fits = np.zeros(len(pts), dtype=bool)
        for lx in np.linspace(bx0, bx1, 7):
            for ly in np.linspace(by0, by1, 7):
                d = pts - (lx, ly)
                rng_ok = np.abs(np.hypot(d[:, 0], d[:, 1]) - det.range_m) <= lab.RANGE_BOUND_M
                # theta = bearing - alpha + w, |w| <= e_a, theta in the heading arc
                theta = np.arctan2(d[:, 1], d[:, 0]) - det.bearing_rad
                off = np.mod(theta - (arc.start - lab.BEARING_BOUND_RAD), 2 * math.pi)
                ang_ok = off <= arc.width + 2 * lab.BEARING_BOUND_RAD
                fits |= rng_ok & ang_ok
        ok &= fits
    return float(ok.sum()) * step * step


def tightness(samples: int) -> np.ndarray:
    rng = np.random.default_rng(3)
    loc = lab.localizer()
    path = omni_walk((0.15, -0.65), 40 + samples, lab.SCAN_PERIOD_S, lab.MAX_SPEED_MPS, lab.DRIVE_REGION, rng)
    ratios = []
    for k in range(1, 40 + samples + 1):
        i = k % 3
        loc.predict(lab.SCAN_PERIOD_S)
        det = detect(lab.LIDAR_POSES[i], path[k], lab.BEARING_BOUND_RAD, lab.RANGE_BOUND_M, rng)
        prior = loc.state.markers[0]
        sensor = loc.state.sensors[i]
        loc.update({i: [det]})
        if k > 40:
            exact = exact_area(prior, [sensor.position], [sensor.heading], [(i, det)])
            ratios.append(loc.state.markers[0].area / exact)
    return np.array(ratios)


def describe(name: str, t: np.ndarray, baseline: float) -> None:
    print(
        f"{name:<44} median {1e3 * np.median(t):7.3f} ms   p99 {1e3 * np.percentile(t, 99):7.3f} ms"
        f"   x{np.median(t) / baseline:5.2f} baseline"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=600)
    parser.add_argument("--tightness-samples", type=int, default=30)
    args = parser.parse_args()
    base = lab_times(args.steps, LocalizerConfig(update_sensors=False))
    b = float(np.median(base))
    describe("baseline: lab, sensor sets held fixed", base, b)
    lab_steps = lab_times(args.steps)
    describe("lab: 3 lidars, 1 marker, sensors updated", lab_steps, b)
    valet, seen = valet_times(max(40, args.steps // 6))
    describe(f"valet: 21 cameras ({seen:.1f} see the car), 4 markers", valet, b)
    with use_kernels(False):
        lab_ref = lab_times(args.steps)
        valet_ref, _ = valet_times(max(40, args.steps // 6))
    describe("lab, pure-Python reference geometry", lab_ref, b)
    describe("valet, pure-Python reference geometry", valet_ref, b)
    print(f"compiled / reference: lab x{np.median(lab_steps) / np.median(lab_ref):.2f},"
          f" valet x{np.median(valet) / np.median(valet_ref):.2f}")  # fmt: skip
    r = tightness(args.tightness_samples)
    print(
        f"tightness (lab, one update): conservatism ratio median {np.median(r):.3f}, max {r.max():.3f}"
        f" over {len(r)} updates"
    )


if __name__ == "__main__":
    main()

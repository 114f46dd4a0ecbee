"""Polytope, ellipsoid and EKF on the same detections from simulated lidar scans, in completion order.

    python benchmarks/compare_lab_scans.py [--revolutions N] [--seeds S]

The scans are those the RPLidar emulator renders (``hilloc.simulation.scans.simulate_scan`` of
the default ``Scene``: the bar on its path, walls, clutter), three lidars with staggered phases,
processed in the order they complete, so detections often arrive older than the sets. The
polytope runs inside ``LabPipeline`` unchanged; the ellipsoid and the EKF are fed the very
detections of each ``StepResult`` with the pipeline's own timing rules (in order: predict by the
time since the last fold, then update; late: ``fold_late``; an empty result: report and start
over from the field). Truth: the scene's bar centre at the step's time. Bounds as
``tests/test_pipeline.py`` sets them (e_a = 4 deg, e_r = 0.05 m). This is what
``hilloc live --estimators polytope,ellipsoid,ekf`` would show, without the live loop's wiring.
The polytope's time includes the pipeline's detection of the bar in the scan; the others' do not.
"""

from __future__ import annotations

import argparse
import math
import time
from dataclasses import replace

import numpy as np

from hilloc.config import load_calibration, load_hardware
from hilloc.estimators.ellipsoidal_lab import EkfLabLocalizer, EllipsoidalLabLocalizer, ball_around, lidar_pose_of
from hilloc.evaluation.containment import containment
from hilloc.live.pipeline import LabPipeline
from hilloc.perception.bar_detector import DetectorConfig
from hilloc.simulation import lab
from hilloc.simulation.scans import simulate_scan
from hilloc.simulation.scene import Scene

E_A, E_R = math.radians(1.0), 0.02
BEARING_BOUND, RANGE_BOUND = math.radians(4.0), 0.05


def completed_scans(revolutions: int, rng: np.random.Generator, scene: Scene):
    period = 1 / 5.5
    offsets = (0.0, 0.061, 0.122)
    plan = sorted(
        (k * period + offsets[i] + period, i, k * period + offsets[i]) for k in range(revolutions) for i in range(3)
    )
    for _, i, t0 in plan:
        yield simulate_scan(scene, f"lidar{i + 1}", lab.LIDAR_POSES[i], t0, rng, E_A, E_R)[0]


def run(revolutions: int, seed: int) -> dict[str, dict[str, list[float]]]:
    hardware = load_hardware("hardware/lab.toml")
    calibration = load_calibration("calibration/lab.toml", hardware)
    bounds = tuple(replace(c, bearing_bound_rad=BEARING_BOUND, range_bound_m=RANGE_BOUND) for c in calibration.lidars)
    calibration = replace(calibration, lidars=bounds)
    scene = Scene()
    detector = DetectorConfig(bar_radius_m=scene.bar_radius_m, bearing_noise_rad=E_A, range_noise_m=E_R)
    pipeline = LabPipeline(hardware, calibration, detector)
    lidars = [lidar_pose_of(calibration.lidar(h.lidar_id)) for h in hardware.lidars]
    field = ball_around(hardware.field_polygon)
    others = {
        "ellipsoid": EllipsoidalLabLocalizer(lidars, calibration.max_speed_mps, field),
        "ekf": EkfLabLocalizer(lidars, calibration.max_speed_mps, field.center, field.shape / 3.5**2),
    }
    clock: dict[str, float | None] = dict.fromkeys(others)
    out = {name: {"inside": [], "area": [], "ms": [], "restarts": []} for name in ("polytope", *others)}
    for scan in completed_scans(revolutions, np.random.default_rng(seed), scene):
        t0 = time.perf_counter()
        result = pipeline.process(scan)
        polytope_ms = 1e3 * (time.perf_counter() - t0)
        if result is None:
            continue
        truth = scene.bar_centre(result.time_s)
        check = containment(result.state, truth, hardware.robot_radius_m)
        out["polytope"]["inside"].append(float(check.marker_inside))
        out["polytope"]["area"].append(check.marker_set_area_m2)
        out["polytope"]["ms"].append(polytope_ms)
        out["polytope"]["restarts"].append(float(result.reinitialized))
        measurement = {pipeline.lidar_index[result.lidar_id]: [d.as_detection() for d in result.detections]}
        t = sum(d.time_s for d in result.detections) / len(result.detections)
        for name, est in others.items():
            t1 = time.perf_counter()
            if clock[name] is None or t >= clock[name]:
                if clock[name] is not None:
                    est.predict(t - clock[name])
                clock[name] = t
                status = est.update(measurement)
            else:
                status = est.fold_late(measurement, clock[name] - t)
            restarted = not status.ok
            if restarted:
                if name == "ekf":
                    est.reinitialize(field.center, field.shape / 3.5**2)
                else:
                    est.reinitialize(field)
            out[name]["ms"].append(1e3 * (time.perf_counter() - t1))
            judgement = est.judge(scene.bar_centre(clock[name]))
            out[name]["inside"].append(float(judgement.marker_inside))
            out[name]["area"].append(judgement.area_m2)
            out[name]["restarts"].append(float(restarted))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--revolutions", type=int, default=120)
    parser.add_argument("--seeds", type=int, default=2)
    args = parser.parse_args()
    merged: dict[str, dict[str, list[float]]] = {}
    for seed in range(args.seeds):
        for name, parts in run(args.revolutions, seed).items():
            for key, values in parts.items():
                merged.setdefault(name, {}).setdefault(key, []).extend(values[30:] if key == "area" else values)
    steps = len(merged["polytope"]["inside"])
    print(f"simulated lidar scans, {args.seeds} seeds x {args.revolutions} revolutions x 3 lidars: {steps} folds")
    header = ("estimator", "contained", "restarts", "median area (m2)", "median ms", "p99 ms")
    print(f"{header[0]:10s} {header[1]:>10s} {header[2]:>9s} {header[3]:>17s} {header[4]:>10s} {header[5]:>8s}")
    for name, parts in merged.items():
        ms = np.array(parts["ms"])
        print(
            f"{name:10s} {100 * np.mean(parts['inside']):9.1f}% {int(sum(parts['restarts'])):9d} "
            f"{np.median(parts['area']):17.4f} {np.median(ms):10.3f} {np.percentile(ms, 99):8.3f}"
        )


if __name__ == "__main__":
    main()

"""A short simulated run of the lab localizer, for ``hilloc simulate``."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TextIO

import numpy as np

from hilloc.simulation import lab
from hilloc.simulation.world import NoiseMode, detect, omni_walk


@dataclass(frozen=True)
class RunSummary:
    steps: int
    contained_steps: int
    failures: int
    median_marker_area_m2: float
    max_marker_area_m2: float


def run_lab_simulation(steps: int, seed: int, noise: NoiseMode, out: TextIO | None = None) -> RunSummary:
    """Drive the simulated robot for ``steps`` scans (lidars in turn) and check containment."""
    rng = np.random.default_rng(seed)
    loc = lab.localizer()
    path = omni_walk((0.15, -0.65), steps, lab.SCAN_PERIOD_S, lab.MAX_SPEED_MPS, lab.DRIVE_REGION, rng)
    contained = failures = 0
    areas = []
    if out:
        out.write(f"{'step':>4} {'lidar':>5} {'contained':>9} {'marker m^2':>11} {'body m^2':>9} {'dist mm':>8}\n")
    for k in range(1, steps + 1):
        lidar = k % len(lab.LIDAR_POSES)
        loc.predict(lab.SCAN_PERIOD_S)
        detection = detect(lab.LIDAR_POSES[lidar], path[k], lab.BEARING_BOUND_RAD, lab.RANGE_BOUND_M, rng, noise)
        status = loc.update({lidar: [detection]})
        state = loc.state
        marker = state.markers[0]
        truth = tuple(path[k])
        ok = status.ok and marker.contains(truth) and state.body.contains_disk(truth, lab.ROBOT_RADIUS_M)
        contained += ok
        failures += not status.ok
        areas.append(marker.area)
        if out:
            note = "" if status.ok else f"  EMPTY {status.emptied}: {status.cause}"
            out.write(
                f"{k:>4} {lidar:>5} {'yes' if ok else 'NO':>9} {marker.area:>11.5f} {state.body.area:>9.4f} "
                f"{1000 * _centre_distance(marker, truth):>8.1f}{note}\n"
            )
    summary = RunSummary(steps, contained, failures, float(np.median(areas)), float(max(areas[min(10, steps - 1) :])))
    if out:
        out.write(
            f"contained at {contained}/{steps} steps, {failures} empty-set events; marker set area median "
            f"{summary.median_marker_area_m2:.4f} m^2, max after step 10 {summary.max_marker_area_m2:.4f} m^2\n"
        )
    return summary


def _centre_distance(polygon, point) -> float:
    cx, cy = polygon.centroid
    return math.hypot(cx - point[0], cy - point[1])

"""Simulated scans of the lab with one lidar fooled: the bar hidden from it while it sees a chair leg.

The case the q-relaxed update is for (Kieffer et al. 2000's outliers, in the lab): during a stretch
of revolutions one lidar's view of the bar is blocked and a leg near the robot is the only new
object it sees, so its detections hold no bar and its update's assumption ("the bar is among the
candidates") fails. Pure (``simulate_scan``), for tests and benchmarks.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import replace

import numpy as np

from hilloc.frames import LidarScan
from hilloc.simulation import lab
from hilloc.simulation.scans import simulate_scan
from hilloc.simulation.scene import Scene, chair_leg
from hilloc.simulation.world import Pose2D

#: Per-sample noise of the simulated lidars (as tests/test_pipeline.py).
NOISE_BEARING_RAD, NOISE_RANGE_M = math.radians(1.0), 0.02
PERIOD_S = 1 / 5.5
PHASES_S = (0.0, 0.061, 0.122)


def fooled_lidar_scans(
    revolutions: int,
    rng: np.random.Generator,
    scene: Scene,
    leg_offset_m: tuple[float, float] | None,
    fooled: int = 2,
    fooled_revolutions: tuple[int, int] = (12, 30),
) -> Iterator[tuple[LidarScan, bool]]:
    """(scan, fooled?) for the three lab lidars (staggered phases) in the order the scans complete.

    Lidar ``fooled`` (index), in revolutions [start, stop), does not see the bar and sees a chair
    leg at ``leg_offset_m`` from where the bar is at the scan's start; None: no one is fooled.
    """
    hidden = replace(scene, robot=lambda t: Pose2D(100.0, 100.0, 0.0))  # out of every lidar's reach
    start, stop = fooled_revolutions
    plan = sorted((k * PERIOD_S + PHASES_S[i] + PERIOD_S, i, k) for k in range(revolutions) for i in range(3))
    for _, i, k in plan:
        t0 = k * PERIOD_S + PHASES_S[i]
        is_fooled = leg_offset_m is not None and i == fooled and start <= k < stop
        seen = scene
        if is_fooled:
            bx, by = scene.bar_centre(t0)
            seen = replace(hidden, clutter=(chair_leg((bx + leg_offset_m[0], by + leg_offset_m[1])),))
        scan, _ = simulate_scan(seen, f"lidar{i + 1}", lab.LIDAR_POSES[i], t0, rng, NOISE_BEARING_RAD, NOISE_RANGE_M)
        yield scan, is_fooled

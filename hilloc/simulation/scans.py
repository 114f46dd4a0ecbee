"""Lidar scans simulated without a device (pure): for tests of perception and estimation.

The protocol-level emulator (``hilloc.devices.rplidar.emulator``) sends the same beams
over the wire; both turn the head clockwise, as an A1 does, at ``rotation_hz``.
"""

from __future__ import annotations

import math

import numpy as np

from hilloc.frames import LidarScan
from hilloc.simulation.scene import Scene
from hilloc.simulation.world import Pose2D


def beam_direction(t: float, rotation_hz: float) -> float:
    """The beam's direction in the lidar frame (CCW radians) at time t: the head turns clockwise."""
    return -2 * math.pi * ((t * rotation_hz) % 1.0)


def simulate_scan(
    scene: Scene,
    lidar_id: str,
    pose: Pose2D,
    t_start: float,
    rng: np.random.Generator,
    bearing_bound_rad: float = 0.0,
    range_bound_m: float = 0.0,
    rotation_hz: float = 5.5,
    sample_period_s: float = 500e-6,
) -> tuple[LidarScan, np.ndarray]:
    """One revolution from ``t_start``, with noise drawn inside the bounds; also returns which
    samples hit the marker bar (truth for tests)."""
    n = int(round(1.0 / (rotation_hz * sample_period_s)))
    times = t_start + sample_period_s * np.arange(n)
    angles, ranges, hits, kept_times = [], [], [], []
    for t in times:
        direction = beam_direction(float(t), rotation_hz)
        world = pose.heading + direction
        r = scene.ray_cast((pose.x, pose.y), world, float(t))
        if not math.isfinite(r):
            continue
        bx, by = scene.bar_centre(float(t))
        to_bar = math.hypot(bx - pose.x, by - pose.y)
        along = (bx - pose.x) * math.cos(world) + (by - pose.y) * math.sin(world)
        miss = math.sqrt(max(0.0, to_bar**2 - along**2))
        front = along - math.sqrt(max(0.0, scene.bar_radius_m**2 - miss**2))  # where the beam meets the bar
        hits.append(miss <= scene.bar_radius_m + 1e-9 and abs(r - front) < 1e-6)
        noisy = direction + rng.uniform(-bearing_bound_rad, bearing_bound_rad)
        angles.append(math.remainder(noisy, 2 * math.pi))
        ranges.append(max(0.0, r + rng.uniform(-range_bound_m, range_bound_m)))
        kept_times.append(float(t))
    scan = LidarScan(
        lidar_id=lidar_id,
        serial="simulated",
        t_start_s=float(times[0]),
        t_end_s=float(times[-1]),
        wall_time_s=float(times[0]),
        angles_rad=np.array(angles),
        ranges_m=np.array(ranges),
        quality=np.full(len(angles), 47, dtype=np.uint8),
        sample_times_s=np.array(kept_times),
    )
    return scan, np.array(hits, dtype=bool)

"""Recorded sessions made up from a known truth, for testing calibration (pure + one file).

A detection-only raw log as a lab would record it: OptiTrack frames of the robot at 120 Hz
(with millimetre-level jitter; or sparse, ``truth_period_s`` apart as in a real export at
~4 Hz; with ``frozen`` spans in which Motive repeats the last pose, as when it loses the
body, then jumps), and each lidar's detections of the bar at its scan rate with
noise drawn inside known bounds, optional clutter detections, and a clock offset between
the lidars and OptiTrack. The config recorded with it carries the *nominal* poses, as a
first guess; the true poses differ.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hilloc.frames import MocapFrame, RigidBodyPose
from hilloc.live.recording import RecordingWriter
from hilloc.perception.bar_detector import BarDetection
from hilloc.simulation.scene import lissajous
from hilloc.simulation.world import Pose2D


@dataclass(frozen=True)
class SessionTruth:
    poses: dict[str, Pose2D]
    bearing_bounds_rad: dict[str, float]
    range_bounds_m: dict[str, float]
    clock_offset_s: float
    max_speed_mps: float
    drawn_bearing_max: dict[str, float]
    drawn_range_max: dict[str, float]


def write_detection_session(
    path: Path,
    hardware_toml: str,
    calibration_toml: str,
    true_poses: dict[str, Pose2D],
    bearing_bounds_rad: dict[str, float],
    range_bounds_m: dict[str, float],
    clock_offset_s: float = 0.0,
    duration_s: float = 60.0,
    max_speed_mps: float = 0.10,
    clutter_per_scan: float = 0.0,
    jitter_m: float = 0.0002,
    seed: int = 0,
    truth_period_s: tuple[float, float] | None = None,
    frozen: tuple[tuple[float, float], ...] = (),
) -> SessionTruth:
    """``truth_period_s`` = (shortest, longest) time between truth frames, drawn uniformly
    (default: 120 Hz); ``frozen`` = (start, duration) spans, seconds from the start."""
    rng = np.random.default_rng(seed)
    robot = lissajous((0.15, -0.65), (0.35, 0.25), max_speed_mps, period_s=30.0)
    writer = RecordingWriter(path)
    writer.config(hardware_toml, calibration_toml, {"session": path.stem, "sim": False})
    t0 = 1000.0
    if truth_period_s is None:
        truth_times = [t0 + k / 120.0 for k in range(int(duration_s * 120))]
    else:
        truth_times = list(t0 + np.cumsum(rng.uniform(*truth_period_s, size=int(duration_s / truth_period_s[0]))))
        truth_times = [t for t in truth_times if t < t0 + duration_s]
    events = [(t, "mocap", None) for t in truth_times]
    for j, lidar_id in enumerate(true_poses):
        events += [(t0 + 0.05 * j + k / 5.5, "lidar", lidar_id) for k in range(int(duration_s * 5.5))]
    drawn_b = dict.fromkeys(true_poses, 0.0)
    drawn_r = dict.fromkeys(true_poses, 0.0)
    body = None
    for number, (t, kind, lidar_id) in enumerate(sorted(events, key=lambda e: e[0])):
        p = robot(t)
        if kind == "mocap":
            lost = any(start <= t - t0 < start + span for start, span in frozen)
            if not (lost and body):
                x, y = p.x + rng.normal(0, jitter_m), p.y + rng.normal(0, jitter_m)
                body = RigidBodyPose("robot", 1, x, y, p.heading, 0.25, True, 0.0002)
            writer.mocap(MocapFrame(number, t - t0, t, t, (body,)))
            continue
        pose = true_poses[lidar_id]
        wb = rng.uniform(-1, 1) * bearing_bounds_rad[lidar_id]
        wr = rng.uniform(-1, 1) * range_bounds_m[lidar_id]
        drawn_b[lidar_id] = max(drawn_b[lidar_id], abs(wb))
        drawn_r[lidar_id] = max(drawn_r[lidar_id], abs(wr))
        bearing = math.remainder(math.atan2(p.y - pose.y, p.x - pose.x) - pose.heading + wb, 2 * math.pi)
        distance = math.hypot(p.x - pose.x, p.y - pose.y) + wr
        detections = [BarDetection(lidar_id, bearing, distance, t + clock_offset_s, 1)]
        for _ in range(rng.poisson(clutter_per_scan)):
            bearing_c, range_c = float(rng.uniform(-math.pi, math.pi)), float(rng.uniform(0.3, 4.0))
            detections.append(BarDetection(lidar_id, bearing_c, range_c, t + clock_offset_s, 1))
        rng.shuffle(detections)
        writer.detections(lidar_id, t + clock_offset_s, detections)
    writer.close()
    return SessionTruth(dict(true_poses), dict(bearing_bounds_rad), dict(range_bounds_m), clock_offset_s,
                        max_speed_mps, drawn_b, drawn_r)  # fmt: skip

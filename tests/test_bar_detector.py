"""Marker detection on emulated scans with clutter: the bar is found whenever it can be, with
its error inside the bounds the noise and the bar's radius allow."""

import contextlib
import math
import queue
import time

import numpy as np
import pytest

from hilloc.devices.rplidar.emulator import RPLidarEmulator
from hilloc.devices.rplidar.reader import RPLidarReader
from hilloc.perception.bar_detector import BackgroundModel, DetectorConfig, detect_bars
from hilloc.simulation import lab
from hilloc.simulation.scans import simulate_scan
from hilloc.simulation.scene import Cylinder, Scene, chair_leg, walking_person
from hilloc.simulation.world import Pose2D

E_A, E_R = math.radians(1.0), 0.02


def cluttered_scene() -> Scene:
    return Scene(clutter=(walking_person((-0.3, -0.2), (0.6, -0.3)), chair_leg((0.5, -1.0))))


def error_bounds(true_range: float, radius: float) -> tuple[float, float, float]:
    """Bearing bound, and range error interval, of an axis estimate from surface samples."""
    return E_A + math.asin(radius / (true_range - radius)), -E_R, E_R + radius


def truth(scene, pose, t):
    bx, by = scene.bar_centre(t)
    return math.atan2(by - pose.y, bx - pose.x) - pose.heading, math.hypot(bx - pose.x, by - pose.y)


def matching(detections, scene, pose, lag_s=0.0):
    """The detections within the error bounds of the bar's axis at their own times (or up to
    ``lag_s`` before: a reader stamps samples when they arrive)."""
    out = []
    for d in detections:
        for t in np.linspace(d.time_s - lag_s, d.time_s, 11 if lag_s else 1):
            bearing, rng = truth(scene, pose, float(t))
            b_bound, r_lo, r_hi = error_bounds(rng, scene.bar_radius_m)
            err_b = abs(math.remainder(d.bearing_rad - bearing, 2 * math.pi))
            err_r = d.range_m - rng
            if err_b <= b_bound + 1e-9 and r_lo - 1e-9 <= err_r <= r_hi + 1e-9:
                out.append((err_b, err_r))
                break
    return out


def separable(scene, pose, t, margin):
    """Whether the bar stands out of the static scene (walls, chair leg) behind it by more than
    the margin plus the range noise of sample and background, across the bearing slack."""
    static = Scene(room=scene.room, clutter=tuple(c for c in scene.clutter if c.radius_m < 0.03),
                   bar_radius_m=scene.bar_radius_m, robot=lambda _t: Pose2D(99.0, 99.0, 0.0))  # fmt: skip
    bearing, rng = truth(scene, pose, t)
    world = pose.heading + bearing
    # The detector compares a sample with the background over its bearing noise and a bin
    # either side; the bar's samples lie within asin(R / D) of its axis, plus their noise.
    window = math.asin(scene.bar_radius_m / rng) + 2 * E_A + 2 * math.radians(1.0)
    behind = min(static.ray_cast((pose.x, pose.y), world + k, t) for k in np.linspace(-window, window, 25))
    # A bar closer to another object than the detector's joining reach (2R + 2 e_r +
    # D (2 e_a + 1.5 deg), 15 cm at 1 m here) is one cluster with it: not counted.
    bx, by = scene.bar_centre(t)
    reach = 2 * scene.bar_radius_m + 2 * E_R + rng * (2 * E_A + math.radians(1.5))
    crowded = any(math.hypot(x - bx, y - by) - r - scene.bar_radius_m < reach for x, y, r in scene.cylinders(t)[1:])
    return rng + scene.bar_radius_m < behind - margin - 2 * E_R and not crowded


@pytest.mark.parametrize("lidar", [0, 1, 2])
def test_bar_found_in_every_scan_where_it_is_visible(lidar):
    scene = cluttered_scene()
    pose = lab.LIDAR_POSES[lidar]
    rng = np.random.default_rng(lidar)
    config = DetectorConfig(bar_radius_m=scene.bar_radius_m, bearing_noise_rad=E_A, range_noise_m=E_R)
    background = BackgroundModel(config.bins)
    for t in np.linspace(0.0, 60.0, 30):  # learned while the robot and the person move
        background.learn(simulate_scan(scene, "l", pose, float(t), rng, E_A, E_R)[0])
    checked = 0
    for t in np.linspace(61.0, 121.0, 90):
        scan, hits = simulate_scan(scene, "l", pose, float(t), rng, E_A, E_R)
        detections = detect_bars(scan, background, config)
        assert len(detections) <= 6  # the bar, legs, the flanks of what moved
        for d in detections:
            assert scan.t_start_s <= d.time_s <= scan.t_end_s  # the samples' own time
        if not hits.any() or not separable(scene, pose, float(t), config.margin_m):
            continue
        checked += 1
        found = matching(detections, scene, pose)
        assert found, f"t={t:.2f}: bar missed; detections {detections}"
    assert checked >= 45  # most scans count: the bar is usually clear of the clutter


def test_nothing_but_the_background_gives_no_detection():
    scene = Scene(robot=lambda _t: Pose2D(99.0, 99.0, 0.0))  # the robot out of the room
    pose = lab.LIDAR_POSES[0]
    rng = np.random.default_rng(3)
    config = DetectorConfig(bearing_noise_rad=E_A, range_noise_m=E_R)
    background = BackgroundModel(config.bins)
    for t in range(10):
        background.learn(simulate_scan(scene, "l", pose, float(t), rng, E_A, E_R)[0])
    for t in range(10, 30):
        assert detect_bars(simulate_scan(scene, "l", pose, float(t), rng, E_A, E_R)[0], background, config) == []


def test_wide_objects_are_not_bars():
    box = Cylinder(0.3, lambda _t: Pose2D(0.3, -0.6, 0.0))  # a bin, 60 cm across
    scene = Scene(robot=lambda _t: Pose2D(99.0, 99.0, 0.0))
    pose = lab.LIDAR_POSES[0]
    rng = np.random.default_rng(4)
    config = DetectorConfig(bearing_noise_rad=E_A, range_noise_m=E_R)
    background = BackgroundModel(config.bins)
    for t in range(10):
        background.learn(simulate_scan(scene, "l", pose, float(t), rng, E_A, E_R)[0])
    cluttered = Scene(robot=scene.robot, clutter=(box,))
    # At most a grazing sample off its flank survives as a candidate; the surface never does.
    assert len(detect_bars(simulate_scan(cluttered, "l", pose, 11.0, rng, E_A, E_R)[0], background, config)) <= 1


def test_through_the_real_reader_and_emulator():
    """Device bytes -> reader -> detector: every scan after learning holds the bar's detection,
    within the bounds, stamped with the time of its own samples."""
    inner = Scene()
    appears = [math.inf]  # the robot enters 0.2 s after the third scan came (however long the start took)

    def robot(t):  # out of the room until then, while the background is learned
        return inner.robot(t) if t > appears[0] else Pose2D(99.0, 99.0, 0.0)

    scene = Scene(robot=robot, bar_radius_m=inner.bar_radius_m)
    pose = lab.LIDAR_POSES[1]
    emulator = RPLidarEmulator(scene, pose, bytes(16), bearing_bound_rad=E_A, range_bound_m=E_R)
    emulator.start()
    reader = RPLidarReader("lidar2", emulator.url).start()
    config = DetectorConfig(bar_radius_m=scene.bar_radius_m, bearing_noise_rad=E_A, range_noise_m=E_R)
    background = BackgroundModel(config.bins)
    scans = []
    try:
        deadline = time.monotonic() + 20.0
        while len(scans) < 12 and time.monotonic() < deadline:
            with contextlib.suppress(queue.Empty):
                scans.append(reader.frames.get(timeout=0.5))
                if len(scans) == 3:
                    appears[0] = scans[-1].t_end_s + 0.2
    finally:
        reader.stop()
        emulator.close()
    assert len(scans) == 12
    # The emulator's clock is time.monotonic, like the reader's: scene time = host time.
    for s in scans:
        if s.t_end_s < appears[0] - 0.1:
            background.learn(s)
    assert background.scans_learned >= 3
    checked = [s for s in scans if s.t_start_s > appears[0] + 0.1]
    assert len(checked) >= 6
    for s in checked:
        # Reader timestamps lag the emulator's send time by the transfer and, on a loaded
        # machine, by scheduling: allow up to 50 ms (5 mm of robot motion).
        found = matching(detect_bars(s, background, config), scene, pose, lag_s=0.05)
        assert found, "bar missed in a scan"

"""Counterexamples from the sixth adversarial review: the sector-wise streaming fold
(``LabPipeline.stream``, ``SweepDetector``; main at 5584846).

Each test is one concrete, deterministic input (sample streams through the public ``stream``,
every noise inside its bound) and failed on the code under review. Containment is decided
exactly (``exact_oracle.contains``: fractions.Fraction on the float vertices).
"""

import math
from dataclasses import replace

import numpy as np
import pytest
from test_pipeline import BEARING_BOUND, E_A, E_R, RANGE_BOUND
from test_streaming import PERIOD, sectors

from hilloc.config import load_calibration, load_hardware
from hilloc.live.pipeline import LabPipeline
from hilloc.perception.bar_detector import DetectorConfig
from hilloc.simulation import lab
from hilloc.simulation.scans import simulate_scan
from hilloc.simulation.scene import Cylinder, Scene
from hilloc.simulation.world import Pose2D

from exact_oracle import contains

OFFSETS = (0.0, 0.061, 0.122)


@pytest.fixture(scope="module")
def lab_files():
    hardware = load_hardware("hardware/lab.toml")
    calibration = load_calibration("calibration/lab.toml", hardware)
    bounds = tuple(replace(c, bearing_bound_rad=BEARING_BOUND, range_bound_m=RANGE_BOUND) for c in calibration.lidars)
    return hardware, replace(calibration, lidars=bounds)


def parked(at: tuple[float, float], from_s: float = 1.0):
    """Standing still at ``at`` from ``from_s`` on (out of the room before: the background is
    learned without it, as when the robot is parked there after the learning scans)."""
    return lambda t: Pose2D(at[0], at[1], 0.0) if t >= from_s else Pose2D(50.0, 50.0, 0.0)


def revolutions(scene, count, seed, lidars=(0, 1, 2)):
    """Whole simulated revolutions of the lidars (the simulator's own noise, inside E_A, E_R),
    in the order they complete."""
    rng = np.random.default_rng(seed)
    scans = [simulate_scan(scene, f"lidar{i + 1}", lab.LIDAR_POSES[i], k * PERIOD + OFFSETS[i], rng, E_A, E_R)[0]
             for k in range(count) for i in lidars]  # fmt: skip
    return sorted(scans, key=lambda s: s.t_end_s)


def streamed(scans, size):
    """The revolutions cut into sectors of ``size`` samples, in the order their last samples arrive."""
    return sorted((part for s in scans for part in sectors(s, (size,))), key=lambda s: s.t_end_s)


# ----- the sweep's progress summed over each sample's forward step: angle jitter adds up ---------
#: The robot parked at BAR; a chair leg 1.4 m from lidar1, 3.5 deg CCW of the bar's bearing: inside
#: lidar1's sector of the marker set, swept (clockwise) just before the bar.
BAR = (0.1, -0.7)


def _leg_behind_the_bar():
    pose = lab.LIDAR_POSES[0]
    bearing = math.atan2(BAR[1] - pose.y, BAR[0] - pose.x) + math.radians(3.5)
    return (pose.x + 1.4 * math.cos(bearing), pose.y + 1.4 * math.sin(bearing))


def test_angle_jitter_inside_the_noise_bound_does_not_count_as_sweep(lab_files):
    """Input: the three lab lidars' simulated revolutions (``simulate_scan``, bearing noise
    uniform in +-1 deg per sample, ~1 deg apart, seed 0), streamed in sectors of 10 samples; the
    robot parked at BAR, a chair leg just beside the bar's bearing from lidar1 and behind it.
    Expected: every fold ok and holding BAR, as every scan-wise step on the same revolutions does.
    Seen: ``SweepDetector.swept_rad`` summed max(0, step) over the samples, so the jitter of the
    sample angles (within the noise bound, but not monotonic) counted ~6 % more sweep than the
    head turned: the full-revolution rule fired 0.36 rad before the sweep came back to the bar,
    with only the leg pending (lidar3, the leg seen at t = 2.523); the fold took the leg for the
    marker and every later set, reported ok, missed BAR (8 of 17 folds; seed 1 in sectors of one
    sample: 14 of 17)."""
    hardware, calibration = lab_files
    scene = Scene(robot=parked(BAR), clutter=(Cylinder(0.015, parked(_leg_behind_the_bar())),))
    detector = DetectorConfig(bar_radius_m=scene.bar_radius_m, bearing_noise_rad=E_A, range_noise_m=E_R)
    scans = revolutions(scene, 16, seed=0)
    scan_wise = LabPipeline(hardware, calibration, detector)
    for scan in scans:
        result = scan_wise.process(scan)
        assert result is None or (result.status.ok and contains(result.state.markers[0], BAR))
    sector_wise, folds = LabPipeline(hardware, calibration, detector), 0
    for sector in streamed(scans, 10):
        result = sector_wise.stream(sector)
        if result is None:
            continue
        folds += 1
        assert result.status.ok, (result.lidar_id, result.time_s, result.status)
        assert contains(result.state.markers[0], BAR), (result.lidar_id, result.time_s, result.detections)
    assert folds >= 15

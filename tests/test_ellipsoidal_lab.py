"""The ellipsoidal filter and the EKF on the lab's detections (Li et al. 2023 Sec. 6.5 set-up).

Containment is decided by ``Ellipsoid.contains`` (exact near the boundary). Noise at its bounds
("extreme") is the worst case for an outer bound.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from hilloc.estimators.ellipsoidal_lab import (
    EkfLabLocalizer,
    EllipsoidalLabLocalizer,
    LidarPose,
    ball_around,
)
from hilloc.estimators.ellipsoids import Ellipsoid, intersect_ellipsoids
from hilloc.estimators.types import Detection
from hilloc.simulation import lab
from hilloc.simulation.world import detect, omni_walk


def lidars(position_uncertainty_m=lab.POSITION_UNCERTAINTY_M, heading_uncertainty_rad=lab.HEADING_UNCERTAINTY_RAD):
    return [
        LidarPose(p.x, p.y, p.heading, lab.BEARING_BOUND_RAD, lab.RANGE_BOUND_M, position_uncertainty_m,
                  heading_uncertainty_rad)
        for p in lab.LIDAR_POSES
    ]  # fmt: skip


def field_ball():
    x0, y0, x1, y1 = lab.FIELD_BOUNDS
    return ball_around([(x0, y0), (x1, y0), (x1, y1), (x0, y1)])


def run(mode, steps, seed, clutter=False):
    rng = np.random.default_rng(seed)
    path = omni_walk((0.15, -0.65), steps, lab.SCAN_PERIOD_S, lab.MAX_SPEED_MPS, lab.DRIVE_REGION, rng)
    # The lidars' true poses are off their calibrated ones by up to the stated uncertainty.
    u, du = lab.POSITION_UNCERTAINTY_M, lab.HEADING_UNCERTAINTY_RAD
    true_poses = [type(p)(p.x + u, p.y - u, p.heading + du) for p in lab.LIDAR_POSES]
    ell = EllipsoidalLabLocalizer(lidars(), lab.MAX_SPEED_MPS, field_ball())
    inside = []
    for k in range(1, steps + 1):
        i = k % 3
        dets = [detect(true_poses[i], path[k], lab.BEARING_BOUND_RAD, lab.RANGE_BOUND_M, rng, mode)]
        if clutter:
            dets.append(Detection(dets[0].bearing_rad + 1.5, 2.5))
        ell.predict(lab.SCAN_PERIOD_S)
        status = ell.update({i: dets})
        assert status.ok, status
        inside.append(ell.state.ellipsoid.contains(path[k]))
    return ell, inside


@pytest.mark.parametrize("mode", ["uniform", "extreme"])
def test_ellipsoid_contains_the_marker_at_every_step(mode):
    ell, inside = run(mode, 150, seed=1)
    assert all(inside) and ell.state.guaranteed
    assert ell.state.ellipsoid.volume_2d() < 0.15  # it did localize (the field disk is ~57 m^2)


def test_clutter_is_gated_out():
    ell, inside = run("uniform", 60, seed=2, clutter=True)
    assert all(inside)
    assert ell.state.ellipsoid.volume_2d() < 0.15


def test_pose_uncertainty_is_needed():
    """The same run with the lidars' pose uncertainty ignored loses the marker: the test can fail."""
    rng = np.random.default_rng(3)
    path = omni_walk((0.15, -0.65), 150, lab.SCAN_PERIOD_S, lab.MAX_SPEED_MPS, lab.DRIVE_REGION, rng)
    off = [type(p)(p.x + 0.03, p.y - 0.03, p.heading + math.radians(2.0)) for p in lab.LIDAR_POSES]
    ell = EllipsoidalLabLocalizer(lidars(0.0, 0.0), lab.MAX_SPEED_MPS, field_ball())
    lost = 0
    for k in range(1, 151):
        i = k % 3
        ell.predict(lab.SCAN_PERIOD_S)
        status = ell.update({i: [detect(off[i], path[k], lab.BEARING_BOUND_RAD, lab.RANGE_BOUND_M, rng, "extreme")]})
        lost += (not status.ok) or not ell.state.ellipsoid.contains(path[k])
    assert lost > 0


def test_late_detection_folds_in_soundly():
    """A detection one scan old, folded in by ``fold_late``: the marker stays inside."""
    rng = np.random.default_rng(6)
    path = omni_walk((0.15, -0.65), 80, lab.SCAN_PERIOD_S, lab.MAX_SPEED_MPS, lab.DRIVE_REGION, rng)
    ell = EllipsoidalLabLocalizer(lidars(0.0, 0.0), lab.MAX_SPEED_MPS, field_ball())
    for k in range(1, 80):
        i = k % 3
        ell.predict(lab.SCAN_PERIOD_S)
        det = detect(lab.LIDAR_POSES[i], path[k - 1], lab.BEARING_BOUND_RAD, lab.RANGE_BOUND_M, rng, "extreme")
        assert ell.fold_late({i: [det]}, lab.SCAN_PERIOD_S).ok
        judgement = ell.judge(path[k])
        assert judgement.marker_inside and judgement.guaranteed
    assert ell.state.ellipsoid.volume_2d() < 0.15
    outline = ell.outline(32)
    assert outline.shape == (33, 2) and np.allclose(outline[0], outline[-1])
    assert all(ell.state.ellipsoid.normalized_distance(p) == pytest.approx(1.0) for p in outline)


def test_ekf_restore_and_reinitialize():
    ekf = EkfLabLocalizer(lidars(), lab.MAX_SPEED_MPS, np.array([0.15, -0.65]), np.eye(2) * 0.01)
    before = ekf.state
    ekf.predict(1.0)
    ekf.update({0: [Detection(0.2, 1.0)]})
    assert not np.allclose(ekf.state.center, before.center)
    ekf.restore(before)
    np.testing.assert_allclose(ekf.state.shape, before.shape)
    np.testing.assert_allclose(ekf.state.center, before.center)
    assert not ekf.judge(np.array([5.0, 5.0])).marker_inside and not ekf.judge(before.center).guaranteed
    assert ekf.outline(16).shape == (17, 2)


def test_lidar_pose_from_the_lab_calibration():
    from hilloc.config import LidarCalibration
    from hilloc.estimators.ellipsoidal_lab import lidar_pose_of

    c = LidarCalibration("a", 1.0, 2.0, 0.5, 0.01, 0.002, 0.1, 0.05, 0.0)
    assert lidar_pose_of(c) == LidarPose(1.0, 2.0, 0.5, 0.1, 0.05, 0.01, 0.002)


def test_inconsistent_detection_is_a_fault_and_leaves_the_state():
    ell = EllipsoidalLabLocalizer(lidars(), lab.MAX_SPEED_MPS, Ellipsoid(np.array([0.15, -0.65]), np.eye(2) * 0.01))
    before = ell.state
    status = ell.update({0: [Detection(0.0, 9.0)]})
    assert not status.ok and "no detection fits" in status.cause
    assert ell.state is before


def test_intersection_of_ellipsoids_contains_both_and_detects_emptiness():
    rng = np.random.default_rng(4)
    a = Ellipsoid(np.array([0.0, 0.0]), np.array([[1.0, 0.3], [0.3, 0.5]]))
    b = Ellipsoid(np.array([0.8, 0.2]), np.array([[0.4, -0.1], [-0.1, 0.9]]))
    joint = intersect_ellipsoids(a, b)
    assert joint is not None and joint.trace < min(a.trace, b.trace)
    points = rng.uniform(-2, 2, size=(4000, 2))
    both = [p for p in points if a.contains(p) and b.contains(p)]
    assert len(both) > 100 and all(joint.contains(p) for p in both)
    assert intersect_ellipsoids(a, Ellipsoid(np.array([5.0, 5.0]), np.eye(2))) is None


def test_ekf_on_the_lab_tracks_and_says_nothing_guaranteed():
    rng = np.random.default_rng(5)
    path = omni_walk((0.15, -0.65), 100, lab.SCAN_PERIOD_S, lab.MAX_SPEED_MPS, lab.DRIVE_REGION, rng)
    ekf = EkfLabLocalizer(lidars(), lab.MAX_SPEED_MPS, np.array([0.15, -0.65]), np.eye(2) * 0.01)
    errors = []
    for k in range(1, 101):
        i = k % 3
        ekf.predict(lab.SCAN_PERIOD_S)
        ekf.update({i: [detect(lab.LIDAR_POSES[i], path[k], lab.BEARING_BOUND_RAD, lab.RANGE_BOUND_M, rng)]})
        errors.append(np.linalg.norm(ekf.state.center - path[k]))
    assert np.mean(errors[20:]) < 0.05


def test_on_the_pipelines_detections_in_completion_order():
    """The detections LabPipeline makes of simulated scans (late ones the rule), folded into the
    ellipsoid with the pipeline's timing rules: the bar stays inside at every fold."""
    from dataclasses import replace

    from hilloc.config import load_calibration, load_hardware
    from hilloc.estimators.ellipsoidal_lab import lidar_pose_of
    from hilloc.live.pipeline import LabPipeline
    from hilloc.perception.bar_detector import DetectorConfig
    from hilloc.simulation.scans import simulate_scan
    from hilloc.simulation.scene import Scene

    e_a, e_r = math.radians(1.0), 0.02
    hardware = load_hardware("hardware/lab.toml")
    calibration = load_calibration("calibration/lab.toml", hardware)
    bounds = tuple(replace(c, bearing_bound_rad=math.radians(4.0), range_bound_m=0.05) for c in calibration.lidars)
    calibration = replace(calibration, lidars=bounds)
    scene = Scene()
    detector = DetectorConfig(bar_radius_m=scene.bar_radius_m, bearing_noise_rad=e_a, range_noise_m=e_r)
    pipeline = LabPipeline(hardware, calibration, detector)
    lidars = [lidar_pose_of(calibration.lidar(h.lidar_id)) for h in hardware.lidars]
    ell = EllipsoidalLabLocalizer(lidars, calibration.max_speed_mps, ball_around(hardware.field_polygon))
    rng, period, offsets = np.random.default_rng(0), 1 / 5.5, (0.0, 0.061, 0.122)
    plan = sorted((k * period + offsets[i] + period, i, k * period + offsets[i]) for k in range(40) for i in range(3))
    clock, folds, late = None, 0, 0
    for _, i, t0 in plan:
        result = pipeline.process(simulate_scan(scene, f"lidar{i + 1}", lab.LIDAR_POSES[i], t0, rng, e_a, e_r)[0])
        if result is None:
            continue
        measurement = {pipeline.lidar_index[result.lidar_id]: [d.as_detection() for d in result.detections]}
        t = sum(d.time_s for d in result.detections) / len(result.detections)
        if clock is None or t >= clock:
            if clock is not None:
                ell.predict(t - clock)
            clock = t
            status = ell.update(measurement)
        else:
            late += 1
            status = ell.fold_late(measurement, clock - t)
        assert status.ok, status
        assert ell.judge(scene.bar_centre(clock)).marker_inside
        folds += 1
    assert folds > 80 and late > 10
    assert ell.state.ellipsoid.volume_2d() < 0.1


def test_ekf_motion_models():
    rng = np.random.default_rng(7)
    path = omni_walk((0.15, -0.65), 100, lab.SCAN_PERIOD_S, lab.MAX_SPEED_MPS, lab.DRIVE_REGION, rng)
    for motion in ("constant-velocity", "random-walk"):
        ekf = EkfLabLocalizer(lidars(), lab.MAX_SPEED_MPS, np.array([0.15, -0.65]), np.eye(2) * 0.01, motion=motion)
        assert ekf.filter.mean.size == (4 if motion == "constant-velocity" else 2)
        for k in range(1, 101):
            i = k % 3
            ekf.predict(lab.SCAN_PERIOD_S)
            ekf.update({i: [detect(lab.LIDAR_POSES[i], path[k], lab.BEARING_BOUND_RAD, lab.RANGE_BOUND_M, rng)]})
        assert np.linalg.norm(ekf.state.center - path[100]) < 0.1 and ekf.state.dim == 2
    with pytest.raises(ValueError, match="motion"):
        EkfLabLocalizer(lidars(), lab.MAX_SPEED_MPS, np.zeros(2), np.eye(2), motion="ballistic")

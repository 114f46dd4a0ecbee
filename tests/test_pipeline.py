"""The live loop's core: scans from three lidars, processed in the order they complete (so
detections often arrive older than the sets), keep the truth inside the sets at every step."""

import math
from dataclasses import replace

import numpy as np
import pytest

from hilloc.evaluation.containment import containment
from hilloc.live.pipeline import LabPipeline
from hilloc.perception.bar_detector import DetectorConfig
from hilloc.simulation import lab
from hilloc.simulation.scans import simulate_scan
from hilloc.simulation.scene import Scene

E_A, E_R = math.radians(1.0), 0.02  # per-sample lidar noise of the simulation
# Detection-level bounds the estimator is given: noise plus what the bar's radius adds
# (e_a + asin(R / (D - R)) <= 4 deg for D >= 0.35 m; e_r + R = 0.04 m, rounded up).
BEARING_BOUND, RANGE_BOUND = math.radians(4.0), 0.05


def completed_scans(revolutions, rng, scene, offsets=(0.0, 0.061, 0.122), clock_offset_s=0.0):
    """Scans of the three lidars (staggered phases) in the order they complete."""
    period = 1 / 5.5
    plan = sorted(
        (k * period + offsets[i] + period, i, k * period + offsets[i]) for k in range(revolutions) for i in range(3)
    )
    for _, i, t0 in plan:
        scan, _ = simulate_scan(scene, f"lidar{i + 1}", lab.LIDAR_POSES[i], t0, rng, E_A, E_R)
        if clock_offset_s:
            shift = clock_offset_s
            times = scan.sample_times_s + shift
            scan = replace(scan, sample_times_s=times, t_start_s=scan.t_start_s + shift, t_end_s=scan.t_end_s + shift)
        yield scan


def run(pipeline, scans, scene, hardware):
    results = []
    for scan in scans:
        result = pipeline.process(scan)
        if result is None:
            continue
        check = containment(result.state, scene.bar_centre(result.time_s), hardware.robot_radius_m)
        results.append((result, check))
    return results


@pytest.mark.parametrize("seed", [0, 1])
def test_containment_at_every_step_with_out_of_order_detections(lab_files, seed):
    hardware, calibration = lab_files
    scene = Scene()
    detector = DetectorConfig(bar_radius_m=scene.bar_radius_m, bearing_noise_rad=E_A, range_noise_m=E_R)
    pipeline = LabPipeline(hardware, calibration, detector)
    results = run(pipeline, completed_scans(70, np.random.default_rng(seed), scene), scene, hardware)
    assert len(results) > 150
    for result, check in results:
        assert result.status.ok, result.status
        assert check.marker_inside and check.body_inside, (result.step, result.late_by_s, check)
        assert check.boundary_distance_m >= 0
    assert pipeline.late_updates > 20  # out-of-order detections were folded in, not dropped
    assert pipeline.reinitializations == 0 and pipeline.too_late == 0
    assert np.median([c.marker_set_area_m2 for _, c in results[30:]]) < 0.03


def test_a_violated_bound_is_reported_and_the_set_starts_over(lab_files):
    hardware, calibration = lab_files
    # lidar2 turned by 20 deg since it was calibrated: its detections contradict the others'.
    tight = tuple(
        replace(c, heading_rad=c.heading_rad + math.radians(20)) if c.lidar_id == "lidar2" else c
        for c in calibration.lidars
    )
    scene = Scene()
    detector = DetectorConfig(bar_radius_m=scene.bar_radius_m, bearing_noise_rad=E_A, range_noise_m=E_R)
    pipeline = LabPipeline(hardware, replace(calibration, lidars=tight), detector)
    results = run(pipeline, completed_scans(40, np.random.default_rng(2), scene), scene, hardware)
    emptied = [r for r, _ in results if not r.status.ok]
    assert emptied and all(r.reinitialized for r in emptied)
    assert pipeline.reinitializations == len(emptied) == len(pipeline.empty_events)
    assert all(r.status.emptied and r.status.cause for r in emptied)
    # Restarted from what the other lidars' last scans allow (one lidar may be wrong), not the field.
    # (The first, before all three lidars have a scan, has nothing to restart from but the field.)
    small = [r for r in emptied if r.state.markers[0].area < 0.01 * pipeline.field.area]
    assert pipeline.global_restarts == len(small) >= len(emptied) - 1
    assert all(check.marker_inside for r, check in results if r.reinitialized)


def test_without_global_restart_the_set_starts_over_from_the_field(lab_files):
    hardware, calibration = lab_files
    tight = tuple(
        replace(c, heading_rad=c.heading_rad + math.radians(20)) if c.lidar_id == "lidar2" else c
        for c in calibration.lidars
    )
    scene = Scene()
    detector = DetectorConfig(bar_radius_m=scene.bar_radius_m, bearing_noise_rad=E_A, range_noise_m=E_R)
    pipeline = LabPipeline(hardware, replace(calibration, lidars=tight), detector, restart_outliers=None)
    results = run(pipeline, completed_scans(40, np.random.default_rng(2), scene), scene, hardware)
    emptied = [r for r, _ in results if not r.status.ok]
    assert emptied and pipeline.global_restarts == 0
    assert emptied[0].state.markers[0].area == pytest.approx(pipeline.field.area)


def test_the_calibrated_clock_offset_is_applied(lab_files):
    hardware, calibration = lab_files
    offset = 0.35  # the lidars' clock runs 0.35 s ahead of OptiTrack's
    shifted = replace(calibration, lidars=tuple(replace(c, clock_offset_s=offset) for c in calibration.lidars))
    scene = Scene()
    detector = DetectorConfig(bar_radius_m=scene.bar_radius_m, bearing_noise_rad=E_A, range_noise_m=E_R)
    pipeline = LabPipeline(hardware, shifted, detector)
    scans = completed_scans(40, np.random.default_rng(3), scene, clock_offset_s=offset)
    results = run(pipeline, scans, scene, hardware)
    assert results and all(c.marker_inside for _, c in results)


def test_detections_older_than_the_lag_limit_are_counted_not_used(lab_files):
    hardware, calibration = lab_files
    scene = Scene()
    detector = DetectorConfig(bar_radius_m=scene.bar_radius_m, bearing_noise_rad=E_A, range_noise_m=E_R)
    pipeline = LabPipeline(hardware, calibration, detector, max_lag_s=0.001)
    results = run(pipeline, completed_scans(40, np.random.default_rng(4), scene), scene, hardware)
    assert pipeline.too_late > 0 and all(c.marker_inside for _, c in results)


def test_unknown_lidar_is_named(lab_files):
    hardware, calibration = lab_files
    pipeline = LabPipeline(hardware, calibration)
    scan, _ = simulate_scan(Scene(), "lidar9", lab.LIDAR_POSES[0], 0.0, np.random.default_rng(0))
    with pytest.raises(ValueError, match="unknown lidar 'lidar9'"):
        pipeline.process(scan)

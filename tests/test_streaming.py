"""Streaming detection and sector-wise folding: the truth stays inside at every fold (exact),
a sector-wise update never contains less than the scan-wise one, chunking changes nothing."""

import contextlib
import copy
import math
import queue
import time
from dataclasses import replace

import numpy as np
import pytest
from test_pipeline import BEARING_BOUND, E_A, E_R, RANGE_BOUND

from hilloc.config import load_calibration, load_hardware
from hilloc.devices.rplidar.emulator import RPLidarEmulator
from hilloc.devices.rplidar.reader import RPLidarReader
from hilloc.live.pipeline import LabPipeline
from hilloc.perception.bar_detector import BackgroundModel, BarDetection, DetectorConfig, detect_bars
from hilloc.perception.sweep import SweepDetector
from hilloc.simulation import lab
from hilloc.simulation.scans import simulate_scan
from hilloc.simulation.scene import Scene, chair_leg, walking_person

from exact_oracle import contains, contains_all

PERIOD = 1 / 5.5


def sectors(scan, sizes):
    """The scan cut into consecutive sectors of the given sizes (cycled), as a reader streams them."""
    k, start, n = 0, 0, len(scan)
    while start < n:
        end = min(n, start + sizes[k % len(sizes)])
        yield replace(scan, angles_rad=scan.angles_rad[start:end], ranges_m=scan.ranges_m[start:end],
                      quality=scan.quality[start:end], sample_times_s=scan.sample_times_s[start:end],
                      t_start_s=float(scan.sample_times_s[start]), t_end_s=float(scan.sample_times_s[end - 1]),
                      ends_revolution=end == n)  # fmt: skip
        k, start = k + 1, end


def interleaved(revolutions, rng, scene, sizes=(10,), offsets=(0.0, 0.061, 0.122)):
    """Sectors of the three lidars' scans in the order their last samples arrive (as live)."""
    out = []
    for k in range(revolutions):
        for i in range(3):
            scan, _ = simulate_scan(scene, f"lidar{i + 1}", lab.LIDAR_POSES[i], k * PERIOD + offsets[i], rng, E_A, E_R)
            out += list(sectors(scan, sizes))
    return sorted(out, key=lambda s: s.t_end_s)


def cluttered() -> Scene:
    """Chair legs inside the field and a person walking past it: candidates that are not the
    bar, never near enough to it to hide it (when they are, the assumption itself fails, for
    the scan-wise update as much as for the sector-wise one)."""
    return Scene(clutter=(walking_person((-1.5, 0.4), (1.6, 0.3)), chair_leg((0.9, -0.5)), chair_leg((-0.4, -0.9))))


@pytest.mark.parametrize("seed", [0, 1])
def test_truth_inside_at_every_sector_fold_exactly(lab_files, seed):
    hardware, calibration = lab_files
    scene = cluttered()
    detector = DetectorConfig(bar_radius_m=scene.bar_radius_m, bearing_noise_rad=E_A, range_noise_m=E_R)
    pipeline = LabPipeline(hardware, calibration, detector)
    rng = np.random.default_rng(seed)
    folds, ages = 0, []
    for sector in interleaved(60, rng, scene, sizes=(7, 13, 4, 21)):
        result = pipeline.stream(sector)
        if result is None:
            continue
        folds += 1
        assert result.status.ok, result.status
        assert contains(result.state.markers[0], scene.bar_centre(result.time_s)), (result.step, result.late_by_s)
        ages.append(sector.t_end_s - result.newest_sample_s)
    assert folds > 120 and pipeline.reinitializations == 0
    # Sample time, not wall clock: a fold comes within a few sectors of the bar's last sample
    # (a scan-wise fold comes at the end of the revolution, up to 180 ms later).
    assert np.percentile(ages, 99) < 0.03 and max(ages) < PERIOD / 2


def test_a_sector_wise_update_never_contains_less_than_the_scan_wise_one(lab_files):
    hardware, calibration = lab_files
    base = LabPipeline(hardware, replace(calibration, max_speed_mps=0.3))
    rng = np.random.default_rng(7)
    truth = (0.1, -0.7)
    poses = lab.LIDAR_POSES
    t, compared, dropped = 0.0, 0, 0
    for step in range(60):
        i = step % 3
        lidar = f"lidar{i + 1}"
        pose = poses[i]
        bearing = math.atan2(truth[1] - pose.y, truth[0] - pose.x) - pose.heading
        distance = math.hypot(truth[0] - pose.x, truth[1] - pose.y)
        t += 0.06
        bar = BarDetection(lidar, bearing + rng.uniform(-1, 1) * 0.9 * BEARING_BOUND,
                           distance + rng.uniform(-1, 1) * 0.9 * RANGE_BOUND, t, 3)  # fmt: skip
        # Clutter around the bar's bearing, some inside the set's sector, some just outside.
        clutter = [BarDetection(lidar, bearing + rng.uniform(-0.5, 0.5), rng.uniform(0.3, 3.0), t, 2)
                   for _ in range(int(rng.integers(0, 4)))]  # fmt: skip
        candidates = [bar, *clutter]
        rng.shuffle(candidates)
        scan_wise, sector_wise = copy.deepcopy(base), copy.deepcopy(base)
        a = scan_wise.fold(lidar, candidates)
        kept = [d for d in candidates if sector_wise._may_be_marker(lidar, d)]
        assert bar in kept  # the bar is never dropped as provably not the marker
        dropped += len(candidates) - len(kept)
        b = sector_wise.fold(lidar, kept)
        assert a.status.ok and b.status.ok
        assert contains_all(b.state.markers[0], a.state.markers[0].points)
        for sa, sb in zip(a.state.sensors, b.state.sensors, strict=True):
            assert contains_all(sb.position, sa.position.points)
            assert sa.heading.lo in sb.heading and sa.heading.hi in sb.heading
        compared += 1
        base = scan_wise
    assert compared == 60 and dropped > 10


def test_chunking_changes_no_detection_and_the_bar_is_found_as_often_as_scan_wise():
    scene = cluttered()
    pose = lab.LIDAR_POSES[1]
    rng = np.random.default_rng(5)
    config = DetectorConfig(bar_radius_m=scene.bar_radius_m, bearing_noise_rad=E_A, range_noise_m=E_R)
    background = BackgroundModel(config.bins)
    for t in np.linspace(0.0, 30.0, 20):
        background.learn(simulate_scan(scene, "l", pose, float(t), rng, E_A, E_R)[0])
    scans = [simulate_scan(scene, "l", pose, 31.0 + k * PERIOD, rng, E_A, E_R)[0] for k in range(40)]
    whole, chunked = SweepDetector("l", background, config), SweepDetector("l", background, config)
    streamed = [d for s in scans for d in whole.feed(s)]
    assert streamed == [d for s in scans for part in sectors(s, (1, 5, 17, 2)) for d in chunked.feed(part)]
    batch = [d for s in scans for d in detect_bars(s, background, config)]

    def bar_hits(dets):
        def near(d):
            x, y = scene.bar_centre(d.time_s)
            world = pose.heading + d.bearing_rad
            return math.hypot(pose.x + d.range_m * math.cos(world) - x, pose.y + d.range_m * math.sin(world) - y) < 0.1

        return sum(map(near, dets))

    assert bar_hits(streamed) >= bar_hits(batch) - 1 and bar_hits(streamed) >= 30
    for d in streamed:
        assert d.newest_sample_s >= d.time_s


def test_the_reader_streams_sectors_that_make_up_its_revolutions():
    scene = Scene()
    emulator = RPLidarEmulator(scene, lab.LIDAR_POSES[0], bytes(16), bearing_bound_rad=E_A, range_bound_m=E_R)
    emulator.start()
    reader = RPLidarReader("lidar1", emulator.url, sectors=True).start()
    got = []
    try:
        deadline = time.monotonic() + 8.0
        while sum(s.ends_revolution for s in got) < 4 and time.monotonic() < deadline:
            with contextlib.suppress(queue.Empty):
                got.append(reader.frames.get(timeout=0.5))
    finally:
        reader.stop()
        emulator.close()
    ends = [k for k, s in enumerate(got) if s.ends_revolution]
    assert len(ends) == 4 and reader.health().scans == 4 and reader.health().scans_dropped == 0
    times = np.concatenate([s.sample_times_s for s in got[ends[0] + 1 : ends[-1] + 1]])
    assert np.all(np.diff(times) >= 0)  # in order, none repeated across sectors
    for first, last in zip(ends, ends[1:], strict=False):
        revolution = got[first + 1 : last + 1]
        assert len(revolution) >= 10  # streamed in pieces, not at the end of the turn
        assert 300 <= sum(len(s) for s in revolution) <= 400  # one turn of an A1 at 5.5 Hz


def test_a_break_in_the_sweep_cuts_the_pass_and_nothing_of_it_is_folded(lab_files):
    hardware, calibration = lab_files
    scene = cluttered()
    detector = DetectorConfig(bar_radius_m=scene.bar_radius_m, bearing_noise_rad=E_A, range_noise_m=E_R)
    pipeline = LabPipeline(hardware, calibration, detector)
    cut_until, cut_off, folds = None, [], 0
    for sector in interleaved(40, np.random.default_rng(0), scene):
        if sector.lidar_id == "lidar1" and cut_until is not None and sector.t_start_s < cut_until:
            continue  # lidar1 unplugged for 0.1 s, in the middle of a pass over the marker's sector
        result = pipeline.stream(sector)
        pending = pipeline._sweeps["lidar1"].pending
        if cut_until is None and sector.lidar_id == "lidar1" and sector.t_end_s > 3.0 and pending:
            cut_until, cut_off = sector.t_end_s + 0.1, list(pending)
        if result is None:
            continue
        folds += 1
        assert result.status.ok and contains(result.state.markers[0], scene.bar_centre(result.time_s))
        assert not any(d in cut_off for d in result.detections)  # the cut pass is never folded in
    assert cut_off and pipeline.sweep_breaks == 1 and folds > 80


def test_a_streamed_fold_carries_the_sweeps_clock_bound_into_the_motion_slack(lab_files):
    """Kills ``pipeline.stream__mutmut_46`` (the sector-wise fold without the sweep's clock bound):
    sectors from a node whose clock is off by up to 0.5 s fold with every detection's motion slack
    at least v_max x 0.5 s (docs/soundness.md, "Sensors on other hosts")."""
    hardware, calibration = lab_files
    scene = Scene()
    detector = DetectorConfig(bar_radius_m=scene.bar_radius_m, bearing_noise_rad=E_A, range_noise_m=E_R)
    pipeline = LabPipeline(hardware, calibration, detector)
    slacks = []
    pipeline.fold_listeners.append(lambda index, t, dets: slacks.extend(d.motion_slack_m for d in dets))
    bound = 0.5
    for sector in interleaved(25, np.random.default_rng(3), scene):
        pipeline.stream(replace(sector, time_bound_s=bound))
    assert slacks and min(slacks) >= calibration.max_speed_mps * bound


def test_a_fold_within_a_scan_leaves_that_scans_clock_bound_to_its_later_samples(lab_files):
    """Whole revolutions as chunks, each lidar's clock bound 0.5 s and 0 s on alternate
    revolutions: a pass completed within a scan folds there, and the scan's samples after it
    still carry its bound, into the next fold's motion slack (every folded detection whose
    newest sample is in a 0.5-s scan has slack >= v_max x 0.5 s)."""
    hardware, calibration = lab_files
    scene = Scene()
    detector = DetectorConfig(bar_radius_m=scene.bar_radius_m, bearing_noise_rad=E_A, range_noise_m=E_R)
    pipeline = LabPipeline(hardware, calibration, detector)
    handed = []
    pipeline.fold_listeners.append(lambda index, t, dets: handed.append(dets))
    bounded, checked = [], 0
    for k, scan in enumerate(interleaved(30, np.random.default_rng(5), scene, sizes=(100_000,))):
        scan = replace(scan, time_bound_s=0.5 if k // 3 % 2 else 0.0)
        if scan.time_bound_s:
            bounded.append((scan.lidar_id, float(scan.sample_times_s[0]), float(scan.sample_times_s[-1])))
        result = pipeline.stream(scan)
        if result is None:
            continue
        for found, given in zip(result.detections, handed[-1], strict=True):
            if any(lidar == result.lidar_id and lo <= found.newest_sample_s <= hi for lidar, lo, hi in bounded):
                checked += 1
                assert given.motion_slack_m >= calibration.max_speed_mps * 0.5, (result.step, found)
    assert checked > 10


def test_whole_revolutions_fold_every_turn_where_the_bar_is_at_the_scan_end():
    """Whole revolutions streamed as one chunk each (a node's, a replayed log's): where the bar's
    bearing is near the revolution's last sample, its next sweep held a cluster open in the
    sector at every chunk's end, and the pass, looked for only there, never came (lidar1 folded
    nothing for 8.9 s from 4.9 s on, where the scan-wise fold stepped every revolution; the
    flaky-test audit). The pass is looked for within the chunk: every lidar folds at most about
    a second apart, each fold holding the bar (exact)."""
    hardware = load_hardware("hardware/lab.toml")
    calibration = load_calibration("calibration/lab.toml", hardware)
    from hilloc.live.service import SIM_BEARING_NOISE_RAD, SIM_RANGE_NOISE_M
    from hilloc.simulation.world import Pose2D

    detector = DetectorConfig(bar_radius_m=hardware.bar_radius_m, bearing_noise_rad=SIM_BEARING_NOISE_RAD,
                              range_noise_m=SIM_RANGE_NOISE_M)  # fmt: skip
    pipeline = LabPipeline(hardware, calibration, detector)
    scene = Scene(bar_radius_m=hardware.bar_radius_m, robot_radius_m=hardware.robot_radius_m)
    rng = np.random.default_rng(0)
    period = 364 * 500e-6
    folds = {c.lidar_id: [] for c in calibration.lidars}
    for k in range(int(14 / period)):
        for i, c in enumerate(calibration.lidars):
            pose = Pose2D(c.x_m, c.y_m, c.heading_rad)
            scan, _ = simulate_scan(scene, c.lidar_id, pose, k * period + i * 0.05, rng,
                                    SIM_BEARING_NOISE_RAD, SIM_RANGE_NOISE_M)  # fmt: skip
            result = pipeline.stream(scan)
            if result is not None:
                assert result.status.ok and contains(result.state.markers[0], scene.bar_centre(result.time_s))
                folds[c.lidar_id].append(result.time_s)
    for lidar_id, times in folds.items():
        assert max(np.diff([2.0, *times, 14.0])) < 1.5, (lidar_id, max(np.diff([2.0, *times, 14.0])))

"""Counterexamples from the sixth adversarial review: the sector-wise streaming fold
(``LabPipeline.stream``, ``SweepDetector``; main at 5584846).

Each test is one concrete, deterministic input (sample streams through the public ``stream``,
every noise inside its bound). The findings' tests failed on the code under review; the kill
tests pin when a pass over the marker's sector counts as complete (each fails on the mutant it
names). Containment is decided exactly (``exact_oracle.contains``: fractions.Fraction on the
float vertices).
"""

import math
from dataclasses import replace

import numpy as np
import pytest
from test_pipeline import E_A, E_R
from test_streaming import PERIOD, sectors

from hilloc.frames import LidarScan
from hilloc.live.pipeline import LabPipeline, _elapsed_at_most, whole_turn_rad
from hilloc.perception.bar_detector import BarDetection, DetectorConfig
from hilloc.simulation import lab
from hilloc.simulation.scans import simulate_scan
from hilloc.simulation.scene import Cylinder, Scene
from hilloc.simulation.world import Pose2D

from exact_oracle import contains

OFFSETS = (0.0, 0.061, 0.122)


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


@pytest.mark.parametrize(("seed", "size"), [(0, 10), (1, 1)])
def test_angle_jitter_inside_the_noise_bound_does_not_count_as_sweep(lab_files, seed, size):
    """Input: the three lab lidars' simulated revolutions (``simulate_scan``, bearing noise
    uniform in +-1 deg per sample, ~1 deg apart, seed 0 / 1), streamed in sectors of 10 / 1; the
    robot parked at BAR, a chair leg just beside the bar's bearing from lidar1 and behind it.
    Expected: every fold ok and holding BAR, as every scan-wise step on the same revolutions does.
    Seen: ``SweepDetector.swept_rad`` summed max(0, step) over the samples, so the jitter of the
    sample angles (within the noise bound, but not monotonic) counted ~6 % more sweep than the
    head turned: the full-revolution rule fired 0.36 rad before the sweep came back to the bar,
    with only the leg pending (lidar3, the leg seen at t = 2.523); the fold took the leg for the
    marker and every later set, reported ok, missed BAR (8 of 17 folds; seed 1 in sectors of one
    sample: 14 of 17, from lidar3's fold at 2.160). The second case also fails with the new pass
    rule if the sweep's forward steps are summed again."""
    hardware, calibration = lab_files
    scene = Scene(robot=parked(BAR), clutter=(Cylinder(0.015, parked(_leg_behind_the_bar())),))
    detector = DetectorConfig(bar_radius_m=scene.bar_radius_m, bearing_noise_rad=E_A, range_noise_m=E_R)
    scans = revolutions(scene, 16, seed=seed)
    scan_wise = LabPipeline(hardware, calibration, detector)
    for scan in scans:
        result = scan_wise.process(scan)
        assert result is None or (result.status.ok and contains(result.state.markers[0], BAR))
    sector_wise, folds = LabPipeline(hardware, calibration, detector), 0
    for sector in streamed(scans, size):
        result = sector_wise.stream(sector)
        if result is None:
            continue
        folds += 1
        assert result.status.ok, (result.lidar_id, result.time_s, result.status)
        assert contains(result.state.markers[0], BAR), (result.lidar_id, result.time_s, result.detections)
    assert folds >= 15


# ----- when a pass over the marker's sector counts as complete (the open _sector_passed mutants) --
#: A bar parked 1 m from lidar1, at -151 deg in lidar1's frame (behind it, left of its back).
BEHIND = (-1.108, -2.005)
REVOLUTION = int(round(1 / (5.5 * 500e-6)))  # samples of one turn (the simulator's A1 at 5.5 Hz)


def sweep(scene, pose, lidar_id, t0, direction=-1):
    """One noise-free revolution (noise 0 is inside every bound), clockwise as an A1 (-1) or
    counter-clockwise (+1), from lidar-frame angle 0."""
    times = t0 + 500e-6 * np.arange(REVOLUTION)
    angles = [math.remainder(direction * 2 * math.pi * 5.5 * (t - t0), 2 * math.pi) for t in times.tolist()]
    ranges = [scene.ray_cast((pose.x, pose.y), pose.heading + a, t)
              for a, t in zip(angles, times.tolist(), strict=True)]  # fmt: skip
    return LidarScan(lidar_id, "synthetic", float(times[0]), float(times[-1]), float(times[0]), np.array(angles),
                     np.array(ranges), np.full(REVOLUTION, 47, dtype=np.uint8), times)  # fmt: skip


def _seen(calibration, lidar_id, point, time_s):
    c = calibration.lidar(lidar_id)
    dx, dy = point[0] - c.x_m, point[1] - c.y_m
    return BarDetection(lidar_id, math.remainder(math.atan2(dy, dx) - c.heading_rad, 2 * math.pi),
                        math.hypot(dx, dy), time_s, 3)  # fmt: skip


def first_fold(pipeline, scene, pose, sizes, direction=-1, others=("lidar2", "lidar3"), bar=BEHIND):
    """Learn lidar1's background (10 turns, the bar parked from 1.0 s on), let the other lidars
    fold exact detections of the bar (a tight set), then stream lidar1's next turns in sectors of
    ``sizes``: how many samples lidar1 had streamed when its first fold came (None: none in 3 turns)."""
    for k in range(10):
        pipeline.stream(sweep(scene, pose, "lidar1", k * PERIOD, direction))
    for t in (1.90, 1.95):
        for lidar_id in others:
            assert pipeline.fold(lidar_id, [_seen(pipeline.calibration, lidar_id, bar, t)]).status.ok
    streamed = 0
    for k in range(11, 14):
        for part in sectors(sweep(scene, pose, "lidar1", k * PERIOD, direction), sizes):
            streamed += len(part)
            result = pipeline.stream(part)
            if result is not None:
                assert result.status.ok and contains(result.state.markers[0], bar)
                assert any(d.lidar_id == "lidar1" for d in result.detections)
                return streamed
    return None


def test_a_narrow_sector_past_the_wrap_is_folded_within_the_turn(lab_files):
    """Kills ``_sector_passed__mutmut_55`` (the exit's distance taken modulo 3 pi). Input: a tight
    set behind lidar1 (its sector within (-pi, -2 pi / 3) of lidar1's frame), lidar1's clockwise
    turns from angle 0 in sectors of a third of a turn. Expected: the fold at the end of the
    second sector (ending at 2 pi / 3, past the wrap and the sector's exit). The mutant takes the
    exit's distance (exit - angle in (-2 pi, -pi)) modulo 3 pi, over half a turn, and waits for a
    whole turn."""
    hardware, calibration = lab_files
    scene = Scene(robot=parked(BEHIND))
    third = REVOLUTION // 3 + 1
    assert first_fold(LabPipeline(hardware, calibration), scene, lab.LIDAR_POSES[0], (third,)) == 2 * third


def test_a_counter_clockwise_sweep_folds_a_narrow_sector_within_the_turn(lab_files):
    """Kills ``_sector_passed__mutmut_42`` (``direction == 0`` taken as ``direction == 1``). Input:
    the same tight set, lidar1 turning counter-clockwise (the sweep's direction is learned from the
    samples), in sectors of 7 samples. Expected: the fold as soon as the sweep has left the sector
    (at 209 deg, before a whole turn). The mutant never folds a counter-clockwise pass of a
    narrow sector, only whole turns."""
    hardware, calibration = lab_files
    scene = Scene(robot=parked(BEHIND))
    n = first_fold(LabPipeline(hardware, calibration), scene, lab.LIDAR_POSES[0], (7,), direction=+1)
    assert n is not None and n < REVOLUTION * 0.7


def test_a_sector_of_more_than_half_a_turn_is_folded_once_passed(lab_files):
    """A wide sector short of the whole circle is passed like a narrow one (the whole-turn rule is
    for the whole circle only; kills ``if sector.width >= 2 * math.pi`` taken back to the old
    ``>= math.pi``, which waits for a whole turn). Input: lidar1 moved 5 cm outside the field's
    lower edge, facing away from it, the set still the whole field (no other lidar folds), so
    lidar1's sector is the field's bearings: just under half a turn, over it once widened.
    Expected: the fold as soon as the sweep has left the sector, 0.78 of a turn in."""
    hardware, calibration = lab_files
    pose = Pose2D(0.16, -3.81, -math.pi / 2)
    moved = replace(calibration.lidars[0], x_m=pose.x, y_m=pose.y, heading_rad=pose.heading)
    calibration = replace(calibration, lidars=(moved, *calibration.lidars[1:]))
    room = ((-4.0, -5.0), (5.0, -5.0), (5.0, 4.0), (-4.0, 4.0))
    scene = Scene(room=room, robot=parked((0.5, -1.0)))
    n = first_fold(LabPipeline(hardware, calibration), scene, pose, (5,), others=(), bar=(0.5, -1.0))
    assert n is not None and n < REVOLUTION * 0.8


def test_a_turn_of_exactly_the_whole_turn_bound_is_a_whole_turn(lab_files):
    """Kills ``_sector_passed__mutmut_35`` (``>=`` taken as ``>`` in the whole-turn test). Input:
    the set still the whole field (lidar1 inside it: a whole-circle sector), lidar1's clockwise
    samples one at a time, the sample where the net turn first reaches ``whole_turn_rad`` (2 pi,
    twice the noise, the marker's possible turn meanwhile) moved (by less than the sample
    spacing, inside the noise bound) to make the turn exactly that float. Expected: the fold at
    that sample. The mutant waits for the next one."""
    hardware, calibration = lab_files
    pipeline, pose = LabPipeline(hardware, calibration), lab.LIDAR_POSES[0]
    scene = Scene(robot=parked((0.5, -0.2)))
    for k in range(10):
        pipeline.stream(sweep(scene, pose, "lidar1", k * PERIOD))
    jitter = 2 * pipeline.detector.bearing_noise_rad
    turn, previous, streamed = 0.0, None, []
    samples = [part for k in (11, 12) for part in sectors(sweep(scene, pose, "lidar1", k * PERIOD), (1,))]
    first_s = float(samples[0].sample_times_s[0])
    for part in samples:
        a = float(part.angles_rad[0])
        # as ``_sector_passed`` forms it at this sample's time (the window began at the first)
        elapsed = _elapsed_at_most(float(part.sample_times_s[0]), first_s)
        target = whole_turn_rad(calibration.max_speed_mps, elapsed, pipeline.detector.min_range_m, jitter)
        if previous is not None:
            step = math.remainder(a - previous, 2 * math.pi)
            if abs(turn + step) >= target:  # the sample that completes the turn: make it exact
                wanted = -target - turn
                a = next(b for b in (previous + wanted, math.nextafter(previous + wanted, 0.0),
                                     math.nextafter(previous + wanted, -1.0))
                         if turn + math.remainder(b - previous, 2 * math.pi) == -target)  # fmt: skip
                assert abs(a - float(part.angles_rad[0])) < math.radians(1.0)
                part = replace(part, angles_rad=np.array([a]))
                step = math.remainder(a - previous, 2 * math.pi)
            turn += step
        previous = a
        streamed.append(part)
        if abs(turn) >= target:
            break
    assert abs(turn) == target
    results = [pipeline.stream(part) for part in streamed]
    assert all(r is None for r in results[:-1]) and results[-1] is not None
    assert results[-1].status.ok and contains(results[-1].state.markers[0], (0.5, -0.2))


# ----- a whole turn of the sweep is not a pass when the marker moves with the sweep ---------------
def _circling(v_mps, radius_m, pose):
    """Clockwise around ``pose`` (with an A1's sweep) at ``v_mps``, from 1.0 s on (out of the
    room before, while the background is learned)."""

    def path(t):
        a = 0.3 - v_mps / radius_m * t
        return Pose2D(pose.x + radius_m * math.cos(a), pose.y + radius_m * math.sin(a), 0.0)

    return lambda t: path(t) if t >= 1.0 else Pose2D(50.0, 50.0, 0.0)


def _fine_sweep(scene, pose, lidar_id, t0):
    """One noise-free clockwise revolution at 5.5 Hz, a sample every 100 us."""
    times = t0 + 100e-6 * np.arange(int(round(1 / (5.5 * 100e-6))))
    angles = np.array([math.remainder(-2 * math.pi * 5.5 * t, 2 * math.pi) for t in times.tolist()])
    ranges = np.array([scene.ray_cast((pose.x, pose.y), pose.heading + a, t)
                       for a, t in zip(angles.tolist(), times.tolist(), strict=True)])  # fmt: skip
    keep = np.isfinite(ranges)
    return LidarScan(lidar_id, "synthetic", float(times[0]), float(times[-1]), float(times[0]), angles[keep],
                     ranges[keep], np.full(int(keep.sum()), 47, dtype=np.uint8), times[keep])  # fmt: skip


def test_a_whole_turn_is_no_pass_over_a_marker_moving_with_the_sweep(lab_files):
    """Input: a thin bar (2 mm) circling lidar1 clockwise at 0.5 m, at v_max = 1 m/s (2 rad/s,
    with the sweep); twelve thin chair legs 1 m round lidar1; lidar1's noise-free samples every
    100 us in sectors of 10; lidar2 and lidar3 folding exact detections of the bar every 10 ms (a
    tight set). Expected: every fold of lidar1 ok and holding the bar. Seen: the previous fold came
    4 deg after the sweep had passed the bar; the sweep then turned 2 pi + 0.28 rad (the whole-turn
    rule: "a whole revolution since the last fold passed the sector, wherever it is") while the
    bar moved 0.38 rad ahead of it, so the window held no sample of the bar, only a leg: the fold
    at t = 3.865 emptied the set (a re-initialisation, with every noise inside its bound)."""
    hardware, calibration = lab_files
    pose = lab.LIDAR_POSES[0]
    lidars = (replace(calibration.lidars[0], bearing_bound_rad=math.radians(0.6), range_bound_m=0.01),
              *(replace(c, bearing_bound_rad=math.radians(0.3), range_bound_m=0.005) for c in calibration.lidars[1:]))
    calibration = replace(calibration, max_speed_mps=1.0, lidars=lidars)
    robot = _circling(1.0, 0.5, pose)
    legs = tuple(Cylinder(0.002, parked((pose.x + math.cos(b), pose.y + math.sin(b))))
                 for b in np.linspace(0.0, 2 * math.pi, 12, endpoint=False).tolist())  # fmt: skip
    scene = Scene(robot=robot, bar_radius_m=0.002, clutter=legs)
    detector = DetectorConfig(bar_radius_m=0.002, bearing_noise_rad=0.0, range_noise_m=0.0, margin_m=0.05)
    pipeline = LabPipeline(hardware, calibration, detector)
    events = []
    for k in range(22):
        scan = _fine_sweep(scene, pose, "lidar1", k * PERIOD)
        events += [(part.t_end_s, part) for part in (sectors(scan, (10,)) if k >= 10 else [scan])]
    events += [(t + dt, (lidar_id, t + dt)) for t in np.arange(11 * PERIOD, 22 * PERIOD, 0.01).tolist()
               for lidar_id, dt in (("lidar2", 0.0), ("lidar3", 0.005))]  # fmt: skip
    folds = 0
    for _, event in sorted(events, key=lambda e: e[0]):
        if isinstance(event, tuple):
            lidar_id, t = event
            p = robot(t)
            result = pipeline.fold(lidar_id, [_seen(calibration, lidar_id, (p.x, p.y), t)])
        else:
            result = pipeline.stream(event)
            folds += result is not None
        if result is not None:
            p = robot(result.time_s)
            assert result.status.ok, (result.lidar_id, result.time_s, result.detections)
            assert contains(result.state.markers[0], (p.x, p.y)), (result.lidar_id, result.time_s)
    assert folds >= 10


def test_a_whole_circle_sector_waits_for_the_marker_moving_with_the_sweep(lab_files):
    """Input: as above but lidar1 alone (the set still the whole field: lidar1, inside it, has a
    whole-circle sector), four legs 1 m away on the side away from the bar, the bar 0.03 rad
    behind the sweep's start when lidar1's stream begins, circling with it at 2 rad/s.
    Expected: every fold ok and holding the bar. Seen (main at 5584846 and with the net-turn fix
    alone): the whole turn since the stream began passed while the bar stayed ahead of the
    sweep; the fold at t = 1.936 held the legs only and the set missed the bar. Fixed: a
    whole-circle window is a whole turn plus the marker's possible turn meanwhile (v_max over
    the detector's minimum range, ``whole_turn_rad``)."""
    hardware, calibration = lab_files
    pose = lab.LIDAR_POSES[0]
    lidar1 = replace(calibration.lidars[0], bearing_bound_rad=math.radians(0.6), range_bound_m=0.01)
    calibration = replace(calibration, max_speed_mps=1.0, lidars=(lidar1, *calibration.lidars[1:]))
    start = 10 * PERIOD  # lidar1's first streamed sample, at lidar angle 0

    def path(t):
        a = pose.heading + 0.03 - 2.0 * (t - start)
        return Pose2D(pose.x + 0.5 * math.cos(a), pose.y + 0.5 * math.sin(a), 0.0)

    robot = lambda t: path(t) if t >= 1.0 else Pose2D(50.0, 50.0, 0.0)  # noqa: E731
    legs = tuple(Cylinder(0.002, parked((pose.x + math.cos(pose.heading + b), pose.y + math.sin(pose.heading + b))))
                 for b in (2.2, 2.8, 3.4, 4.0))  # fmt: skip
    scene = Scene(robot=robot, bar_radius_m=0.002, clutter=legs)
    detector = DetectorConfig(bar_radius_m=0.002, bearing_noise_rad=0.0, range_noise_m=0.0, margin_m=0.05)
    pipeline, folds = LabPipeline(hardware, calibration, detector), 0
    for k in range(16):
        scan = _fine_sweep(scene, pose, "lidar1", k * PERIOD)
        for part in sectors(scan, (10,)) if k >= 10 else [scan]:
            result = pipeline.stream(part)
            if result is None:
                continue
            folds += 1
            p = robot(result.time_s)
            assert result.status.ok, (result.time_s, result.detections)
            assert contains(result.state.markers[0], (p.x, p.y)), (result.time_s, result.detections)
    assert folds >= 3

"""Counterexamples from the ninth review: the scan-wise fold (``LabPipeline.process``, ``detect_bars``)
at the revolution's start angle (the seam between two revolutions).

Each test is one concrete, deterministic input (noise-free simulated revolutions of lidar1 of the
lab, whose revolutions start at the lidar's angle 0); containment is decided exactly
(``exact_oracle.contains``: fractions.Fraction on the float vertices).
"""

import math
from dataclasses import replace

import numpy as np

from hilloc.config import load_calibration, load_hardware
from hilloc.live.pipeline import LabPipeline
from hilloc.perception.bar_detector import DetectorConfig
from hilloc.simulation import lab
from hilloc.simulation.scans import simulate_scan
from hilloc.simulation.scene import Cylinder, Scene
from hilloc.simulation.world import Pose2D

from exact_oracle import contains

HZ = 5.0  # 400 samples a revolution at the A1's standard 2 k samples/s: each revolution starts at angle 0
PERIOD = 1.0 / HZ
V_MAX = 0.3
LIDAR = lab.LIDAR_POSES[0]
LEARN = 3  # background revolutions (no bar, no leg) before the robot arrives


def _pipeline(range_bound_m: float, kind=LabPipeline):
    hardware = load_hardware("hardware/lab.toml")
    calibration = load_calibration("calibration/lab.toml", hardware)
    lidars = tuple(replace(c, bearing_bound_rad=math.radians(4.0), range_bound_m=range_bound_m,
                           position_uncertainty_m=0.0, heading_uncertainty_rad=0.0)
                   for c in calibration.lidars)  # fmt: skip
    detector = DetectorConfig(bar_radius_m=0.02, bearing_noise_rad=math.radians(1.0), range_noise_m=0.02)
    return kind(hardware, replace(calibration, max_speed_mps=V_MAX, lidars=lidars), detector,
                background_scans=LEARN)  # fmt: skip


def _scan_wise(scene: Scene, pipeline: LabPipeline, count: int) -> tuple[list[tuple[int, float]], int]:
    """Lidar1's first ``count`` revolutions through ``process``: (step, time) of every step that is
    ok with the bar outside the marker set, and how many steps were folded in."""
    rng = np.random.default_rng(0)
    bad, steps = [], 0
    for k in range(count):
        scan, _ = simulate_scan(scene, "lidar1", LIDAR, k * PERIOD, rng, 0.0, 0.0, rotation_hz=HZ)
        r = pipeline.process(scan)
        steps += r is not None
        if r is not None and r.status.ok and not contains(r.state.markers[0], scene.bar_centre(r.time_s)):
            bad.append((r.step, r.time_s))
    return bad, steps


def _arrives(path, at_s: float = LEARN * PERIOD - 0.01):
    return lambda t: path(t) if t >= at_s else Pose2D(50.0, 50.0, 0.0)


# ----- a bar at the seam sampled by a revolution's first and last sample ---------------------------
def test_bar_samples_a_revolution_apart_are_two_detections_each_at_its_own_time():
    """Input: lidar1's noise-free revolutions (5 Hz, 400 samples from angle 0 clockwise, 0.9 deg
    apart); the bar's axis 2 m from lidar1 at +0.45 deg, between the first and the last sample's
    angle, so that revolution 3's first sample (t = 0.6 s) and last sample (0.7995 s) both hit it and
    no other does; between them the bar goes 3 cm straight away from the lidar and back (0.3 m/s,
    v_max); range bound 2 cm. Expected: every step ok holds the bar (each pass a detection at its own
    time: the newest one at 2.0075 m, where the bar was at 2 m). Seen: ``detect_bars`` sorted the
    samples by angle with wrap-around, so the first and the last sample (0.9 deg apart, a revolution
    apart in time) were one cluster, one detection at the mean time 0.69975 s and range 2.0075 m,
    where the bar was at 2.0299 m: the set lost it."""
    t0, t1 = LEARN * PERIOD, (LEARN + 1) * PERIOD - 500e-6
    bearing = LIDAR.heading + math.pi * HZ * 500e-6

    def path(t):
        rho = 2.0 + (V_MAX * min(t - t0, t1 - t) if t0 <= t <= t1 else 0.0)
        return Pose2D(LIDAR.x + rho * math.cos(bearing), LIDAR.y + rho * math.sin(bearing), 0.0)

    scene = Scene(robot=_arrives(path))
    rng = np.random.default_rng(0)
    hits = simulate_scan(scene, "lidar1", LIDAR, t0, rng, 0.0, 0.0, rotation_hz=HZ)[1]
    assert np.nonzero(hits)[0].tolist() == [0, 399]  # the premise
    pipeline = _pipeline(0.02)
    assert _scan_wise(scene, pipeline, LEARN + 1) == ([], 1)
    assert pipeline.unswept_scans == 0


# ----- a bar moving with the sweep at the seam: a revolution that never passes it ------------------
def _with_the_sweep(rho: float = 2.0):
    """The bar ``rho`` from lidar1, going clockwise round it at v_max (with the sweep), met by the beam
    0.6 ms before revolution LEARN + 1 starts (the beam then 0.6 ms of sweep short of angle 0)."""
    omega, rate = 2 * math.pi * HZ, V_MAX / rho
    crossing = (LEARN + 1) * PERIOD - 0.6e-3

    def path(t):
        bearing = LIDAR.heading + omega * 0.6e-3 - rate * (t - crossing)
        return Pose2D(LIDAR.x + rho * math.cos(bearing), LIDAR.y + rho * math.sin(bearing), 0.0)

    return path


def test_a_revolution_that_never_passes_the_bar_is_not_taken_to_hold_it():
    """Input: lidar1's noise-free revolutions (5 Hz, 400 samples from angle 0 clockwise); the bar 2 m
    from lidar1, moving clockwise round it at 0.3 m/s (v_max), with the sweep, and crossing lidar1's
    angle 0 0.6 ms before revolution 4 starts: revolution 3's last sample hits it, revolution 4 has no
    sample on it (the next pass is 0.95 ms later than a revolution: after its last sample); a chair leg
    1.2 m away at -60 deg is a candidate in every revolution. Expected: every step ok holds the bar.
    Seen: revolution 4's only candidate, the leg, was taken to be the bar ("the bar is among the
    scan's candidates"), and the set lost the bar."""
    path = _with_the_sweep()

    leg_at = (LIDAR.x + 1.2 * math.cos(LIDAR.heading - 1.05), LIDAR.y + 1.2 * math.sin(LIDAR.heading - 1.05))
    leg = Cylinder(0.015, _arrives(lambda t: Pose2D(*leg_at, 0.0)))
    scene = Scene(robot=_arrives(path), clutter=(leg,))
    pipeline = _pipeline(0.05)
    assert _scan_wise(scene, pipeline, LEARN + 4) == ([], 4)  # revolution 4 too, after 3's last samples
    assert pipeline.unswept_scans == 0


def test_the_several_robot_pipeline_does_not_take_an_unswept_revolution_to_hold_the_bar():
    """The same input through ``MultiRobotPipeline`` (one robot, whole revolutions scan-wise):
    before it took the pass test of ``LabPipeline.process``, revolution 4's leg was taken for the
    bar there too and the robot's set lost it."""
    from hilloc.live.multi_robot import MultiRobotPipeline

    path = _with_the_sweep()
    leg_at = (LIDAR.x + 1.2 * math.cos(LIDAR.heading - 1.05), LIDAR.y + 1.2 * math.sin(LIDAR.heading - 1.05))
    scene = Scene(robot=_arrives(path), clutter=(Cylinder(0.015, _arrives(lambda t: Pose2D(*leg_at, 0.0))),))
    pipeline = _pipeline(0.05, MultiRobotPipeline)
    rng = np.random.default_rng(0)
    steps = 0
    for k in range(LEARN + 4):
        r = pipeline.process(simulate_scan(scene, "lidar1", LIDAR, k * PERIOD, rng, 0.0, 0.0, rotation_hz=HZ)[0])
        if r is not None:
            steps += 1
            assert not r.status.ok or contains(r.state.markers[0], scene.bar_centre(r.time_s)), r.step
    assert steps == 4 and pipeline.unswept_scans == 0


def test_the_seam_scene_is_what_the_docstring_says():
    """The premise of the test above (not a finding): revolution 3 of lidar1 hits the bar with its
    last sample only, revolution 4 not at all."""
    path = _with_the_sweep()

    scene = Scene(robot=_arrives(path))
    rng = np.random.default_rng(0)
    hits = [simulate_scan(scene, "lidar1", LIDAR, k * PERIOD, rng, 0.0, 0.0, rotation_hz=HZ)[1]
            for k in (LEARN, LEARN + 1)]  # fmt: skip
    assert hits[0][-1] and hits[0].sum() == 1
    assert not hits[1].any()


def test_a_revolution_after_a_dropped_one_is_not_joined_across_the_gap():
    """Input: the scene above, the bar and the leg put there at 0.65 s (after the learned revolutions
    0-2), revolution 3 (the one whose last sample hits the bar) never delivered (a full reader queue),
    then revolutions 4 and 5. Expected: revolution 4 (no sample on the bar; the marker set still the
    field, so no single revolution holds a pass) is not folded in, as the revolution before it in the
    pipeline (2) is not contiguous with it; revolution 5 is, after revolution 4 (its second sample hits
    the bar); every step ok holds the bar. Kills joining across the gap: revolutions 2 and 4 look like a
    sweep of two turns, and their only candidate is the leg."""
    leg_at = (LIDAR.x + 1.2 * math.cos(LIDAR.heading - 1.05), LIDAR.y + 1.2 * math.sin(LIDAR.heading - 1.05))
    leg = Cylinder(0.015, _arrives(lambda t: Pose2D(*leg_at, 0.0), 0.65))
    scene = Scene(robot=_arrives(_with_the_sweep(), 0.65), clutter=(leg,))
    pipeline, rng, bad, steps = _pipeline(0.05), np.random.default_rng(0), [], []
    for k in (0, 1, 2, 4, 5):
        scan, _ = simulate_scan(scene, "lidar1", LIDAR, k * PERIOD, rng, 0.0, 0.0, rotation_hz=HZ)
        r = pipeline.process(scan)
        if r is not None:
            steps.append(k)
            bad += [] if not r.status.ok or contains(r.state.markers[0], scene.bar_centre(r.time_s)) else [k]
    assert (steps, bad, pipeline.unswept_scans) == ([5], [], 1)


def test_the_previous_scan_lends_only_the_tail_a_pass_needs():
    """Kills ``[::+1]`` / ``[::-2]`` for the net turn back from the scan's start in
    ``window_with_a_pass`` (sound either way, the window being checked, but the whole previous
    scan taken): at the seam (revolution 4 above, the set small after three folds) the window is
    the scan after a short tail of the previous one, under a tenth of it."""
    from hilloc.live.pipeline import window_with_a_pass

    scene = Scene(robot=_arrives(_with_the_sweep()))
    pipeline = _pipeline(0.05)
    rng = np.random.default_rng(0)
    scans = [simulate_scan(scene, "lidar1", LIDAR, k * PERIOD, rng, 0.0, 0.0, rotation_hz=HZ)[0]
             for k in range(LEARN + 4)]  # fmt: skip
    for scan in scans[:-1]:
        pipeline.process(scan)
    previous, scan = (pipeline._corrected(s) for s in scans[-2:])
    window = window_with_a_pass(scan, previous, pipeline._pass_needs, pipeline.detector.bearing_noise_rad)
    assert window is not None and 0 < len(window) - len(scan) < len(previous) / 10, (len(window), len(scan))

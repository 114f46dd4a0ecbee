"""Counterexamples from the second adversarial review of soundness (issue 9).

Each test is one concrete, deterministic input decided exactly (fractions.Fraction on float
coordinates; mpmath at 60 digits for angles and curves). Each failed on the code under review
and passes since its fix (docs/soundness.md).
"""

import math
from dataclasses import replace
from fractions import Fraction

import mpmath
import numpy as np

from hilloc.config import load_calibration, load_hardware
from hilloc.estimators.global_init import global_marker_set
from hilloc.estimators.types import Detection, SensorModel, SensorState
from hilloc.evaluation.truth import INSIDE, GroundTruth, judge
from hilloc.frames import LidarScan, MocapFrame, RigidBodyPose
from hilloc.geometry import Arc, ConvexPolygon, Interval
from hilloc.geometry.interval import sin
from hilloc.live.pipeline import LabPipeline
from hilloc.perception.bar_detector import BackgroundModel, BarDetection, DetectorConfig, detect_bars

import exact_oracle as exact


def test_global_marker_set_grows_the_boxes_by_the_displacement_rounded_to_nearest():
    """global_marker_set at 1e7 m: a noise-free lidar at (1e7, 0) sees the marker at range
    1 - 2^-31 (m' = (1e7 + 1 - 2^-31, 0)), displacement g = 1/64 + 3 * 2^-32. The marker now at
    m = m' + (g, 0) = (1e7 + 1 + 1/64 + 2^-32, 0) is consistent, but the paver box [E, E + 1/64]
    that holds it (E = 1e7 + 1 + 1/64) is grown to fl(E - g) = 1e7 + 1 > m'_x (lo - grow is
    rounded to nearest, not down: hilloc/estimators/global_init.py, LidarConsistent.evaluate,
    ``m_lo = lo - grow``), so it is rejected and the hull ends at E: m is 2^-32 = 2.3e-10 m
    outside the restart set."""
    x0 = 1e7
    sensor = SensorState(ConvexPolygon([(x0, 0.0)]), Arc(0.0, 0.0))
    model = SensorModel(0.0, 0.0)
    seen_range = 1 - 2.0**-31
    moved = 1 / 64 + 3 * 2.0**-32
    field = ConvexPolygon([(x0 + 0.5, -0.5), (x0 + 1.5, -0.5), (x0 + 1.5, 0.5), (x0 + 0.5, 0.5)])
    found = global_marker_set([sensor], [model], {0: [Detection(0.0, seen_range)]}, field, q=0,
                              displacement_m={0: moved})  # fmt: skip
    seen = (Fraction(x0) + Fraction(seen_range), Fraction(0))
    now = (seen[0] + Fraction(moved), Fraction(0))  # exactly `moved` from where it was seen
    assert exact.contains(field, now)
    assert exact.contains(found, now)


def test_judge_says_inside_for_a_truth_outside_a_set_ten_thousand_km_wide():
    """judge on a triangle with an edge from (-7.0e6, -8.0e6) to (5.9e6, 7.5e6) m and a truth
    frame at the step's time (reach 0) 2.4e-10 m outside that edge: _at_least's float
    distance is +1.55e-9 m (the differences c - a of ~1.3e7 m and their products round by
    ~1e-9 m each), beyond its 1e-9 m exact-decision window, so it decides in floats and the
    marker verdict is INSIDE (hilloc/evaluation/truth.py, _EXACT_WITHIN_M and _at_least)."""
    a = (-7034081.348099712, -8032001.568110431)
    b = (5851745.984278406, 7511192.792167416)
    truth_xy = (5759363.042720776, 7399758.269636108)
    marker_set = ConvexPolygon([a, b, (-7e6, 7e6)])
    assert marker_set.points[:2] == (a, b)  # a->b is an edge
    assert not exact.contains(marker_set, truth_xy)
    truth = GroundTruth("robot")
    truth.add(MocapFrame(0, 1.0, 1.0, 1.0, (RigidBodyPose("robot", 1, *truth_xy, 0.0, 0.25, True, 0.0),)))
    check = judge(truth, 1.0, marker_set, marker_set, 0.0, 1.0)
    assert check.marker != INSIDE


def test_interval_sine_misses_its_maximum_at_a_large_argument():
    """geometry.interval.sin over the two floats around pi/2 + 2147483670 pi (6.7e9 rad): the
    interval holds that maximum (60 digits), but the candidate t = fl(fl(pi/2) + fl(k pi)) is
    two roundings (2 ulps, 1.9e-6 rad) off and the search allows 1e-12 rad, so the range's
    top is 0.9999999999999967 (hilloc/geometry/interval.py, _periodic_range: the fixed 1e-12
    window and the float t)."""
    mp = mpmath.mp.clone()
    mp.dps = 60
    lo, hi = 6746518922.946844, 6746518922.946845
    peak = mp.pi / 2 + 2147483670 * mp.pi
    assert mp.mpf(lo) <= peak <= mp.mpf(hi)
    assert sin(Interval(lo, hi)).hi >= 1.0


def test_contains_disk_says_a_robot_disk_poking_out_is_inside():
    """ConvexPolygon.contains_disk (the body verdict of hilloc/evaluation/containment.py and of
    hilloc/simulation/run.py) decides in floats: a 0.25 m disk whose centre is 0.25 m minus
    5.0e-17 m from an edge's line pokes out of the triangle, and the float test says inside
    (hilloc/geometry/polygon.py, contains_disk)."""
    triangle = ConvexPolygon([(-1.2600896669038415, -0.792159922807611), (2.2514406082161083, -1.8689422815203738),
                              (0.026335983109748273, 2.6749381641929197)])  # fmt: skip
    centre, radius = (0.8691629991624403, 0.3853535251487884), 0.25
    pts = [exact.rational(p) for p in triangle.points]
    c = exact.rational(centre)
    pokes_out = False
    for k in range(3):
        a, b = pts[k], pts[(k + 1) % 3]
        cross = exact.orient(a, b, c)
        length2 = (b[0] - a[0]) ** 2 + (b[1] - a[1]) ** 2
        pokes_out |= cross < 0 or cross * cross < Fraction(radius) ** 2 * length2
    assert pokes_out
    assert not triangle.contains_disk(centre, radius)


def test_pipeline_restart_after_one_wrong_lidar_misses_the_truth():
    """LabPipeline at 1e7 m (field [1e7 + 0.5, 1e7 + 1.5] x [-0.5, 0.5], v_max = 1 m/s): lidars 1
    and 2, noise-free at (1e7, 0) with a point position, see the marker at t = 1 s; it then
    moves exactly v_max dt along +x; lidar 3 alone is wrong at t = 1 + 1/64 + 3 * 2^-32 s and
    empties the set. docs/soundness.md: the restart 'holds the truth when at most one lidar's
    last scan broke its assumptions', but the restart set ends at x = E = 1e7 + 1 + 1/64 and the
    truth is 3.5e-10 m beyond it: global_init rounds ``lo - grow`` to nearest (the paver box
    holding the truth is grown to fl(E - g) > where lidars 1 and 2 saw the marker)."""
    x0 = 1e7
    hardware = load_hardware("hardware/lab.toml")
    hardware = replace(hardware, field_polygon=((x0 + 0.5, -0.5), (x0 + 1.5, -0.5), (x0 + 1.5, 0.5), (x0 + 0.5, 0.5)))
    calibration = load_calibration("calibration/lab.toml", hardware)
    noise_free = dict(x_m=x0, y_m=0.0, heading_rad=0.0, position_uncertainty_m=0.0, heading_uncertainty_rad=0.0,
                      bearing_bound_rad=0.0, range_bound_m=0.0, clock_offset_s=0.0)  # fmt: skip
    first, second, third = calibration.lidars[:3]
    third = replace(third, x_m=x0 + 1.0, y_m=2.0, heading_rad=0.0, position_uncertainty_m=0.0,
                    heading_uncertainty_rad=0.0, bearing_bound_rad=0.01, range_bound_m=0.01,
                    clock_offset_s=0.0)  # fmt: skip
    calibration = replace(calibration, max_speed_mps=1.0,
                          lidars=(replace(first, **noise_free), replace(second, **noise_free), third))  # fmt: skip
    t1, t2 = 1.0, 1.0 + 1 / 64 + 3 * 2.0**-32
    pipeline = LabPipeline(hardware, calibration)
    # The true sensor: the corner of lidar 1's (and 2's) position box on the x axis.
    sensor_x = pipeline.localizer.state.sensors[0].position.bounds[2]
    seen_range = 0.999999925144948  # the marker seen at sensor_x + seen_range, noise-free
    seen = Fraction(sensor_x) + Fraction(seen_range)
    now = (seen + Fraction(t2) - Fraction(t1), Fraction(0))  # moved exactly v_max (t2 - t1)
    for lidar in ("lidar1", "lidar2"):
        step = pipeline.fold(lidar, [BarDetection(lidar, 0.0, seen_range, t1, 5)])
        assert step.status.ok and exact.contains(step.state.markers[0], (seen, Fraction(0)))
    wrong = pipeline.fold("lidar3", [BarDetection("lidar3", 1.0, 0.5, t2, 5)])  # an outlier
    assert not wrong.status.ok and wrong.reinitialized and pipeline.global_restarts == 1
    assert exact.contains(pipeline.field, now)
    assert exact.contains(wrong.state.markers[0], now)


def test_a_scan_detection_time_is_more_than_half_an_ulp_from_its_samples_mean():
    """detect_bars dates a detection at the float mean of its samples' times (numpy's mean of 23
    times near 2e7 s): 0.87 ulp (3.2e-9 s) before their exact mean. LabPipeline's
    _elapsed_at_most (hilloc/live/pipeline.py) assumes each time it subtracts is within half an
    ulp of the real one, so two such detections, one dated early and one late, can make the
    prediction 0.74 ulp (2.8e-9 s) short: 1.4e-8 m at v_max = 5 m/s, 14x the 1e-9 m guard
    (hilloc/perception/bar_detector.py, ``float(times[k].mean())``)."""
    config = DetectorConfig()
    n = 720
    angles = np.array([math.remainder(-2 * math.pi * k / n, 2 * math.pi) for k in range(n)])
    # 174 samples in: one pass (at angle 0 the bar is two, a revolution apart: review 9), and a float
    # mean of the times 0.87 ulp off (review 9 re-checked that numpy's mean fails here).
    bar = np.abs(angles + 2 * math.pi * 174 / n) < 0.1

    def scan(t0, with_bar):
        times = t0 + 500e-6 * np.arange(n)
        ranges = np.where(bar & with_bar, 0.2, 5.0)
        return LidarScan("lidar1", "sim", float(times[0]), float(times[-1]), float(times[0]), angles, ranges,
                         np.full(n, 47, dtype=np.uint8), times)  # fmt: skip

    background = BackgroundModel(config.bins)
    for k in range(10):
        background.learn(scan(100.0 + k, False))
    seen = scan(20000000.3712345, True)
    (detection,) = detect_bars(seen, background, config)
    exact_mean = sum(Fraction(float(t)) for t in seen.sample_times_s[bar]) / int(bar.sum())
    assert abs(Fraction(detection.time_s) - exact_mean) <= Fraction(math.ulp(detection.time_s)) / 2


def _bar_scan(lidar_id: str, t0: float, with_bar: bool, bar: np.ndarray, angles: np.ndarray) -> LidarScan:
    """720 samples 3.7e-4 s apart from t0: a wall at 5 m, and the bar at 0.18 m where ``bar``."""
    times = t0 + 3.7e-4 * np.arange(len(angles))
    ranges = np.where(bar & with_bar, 0.18, 5.0)
    return LidarScan(lidar_id, "sim", float(times[0]), float(times[-1]), float(times[0]), angles, ranges,
                     np.full(len(angles), 47, dtype=np.uint8), times)  # fmt: skip


def test_pipeline_loses_the_marker_when_scan_times_are_float_means():
    """LabPipeline.process on two lidars' scans at a monotonic clock's 2.09e7 s, v_max = 2 m/s:
    detect_bars dates each detection at the float mean of its 29 samples' times, 1.10 ulp late
    for lidar 1 and 1.90 ulp early for lidar 2 (ulp = 3.7e-9 s) against their exact means, and
    _elapsed_at_most allows only half an ulp per time: the prediction is 2 ulp (7.5e-9 s) short.
    The marker, seen exactly by lidar 1 and moving v_max (1 - 1e-12) along an apothem of the
    8-gon, is 1.8e-9 m outside the set with ok=True (hilloc/perception/bar_detector.py,
    ``times[k].mean()``; hilloc/live/pipeline.py, _elapsed_at_most). Here a detection's time
    is taken as the exact mean of its samples' times."""
    mp = mpmath.mp.clone()
    mp.dps = 60
    angles = np.array([math.remainder(-2 * math.pi * k / 720, 2 * math.pi) for k in range(720)])
    bar = np.abs(angles) < 0.13
    first_scan = _bar_scan("lidar1", 20921712.653613538, True, bar, angles)
    second_scan = _bar_scan("lidar2", 20921713.79498128, True, bar, angles)
    first_time, second_time = (sum(Fraction(float(t)) for t in s.sample_times_s[bar]) / int(bar.sum())
                               for s in (first_scan, second_scan))  # fmt: skip
    v_max = 2.0
    moved = mp.mpf(v_max) * (mp.mpf(second_time.numerator) / second_time.denominator
                             - mp.mpf(first_time.numerator) / first_time.denominator)  # fmt: skip
    hardware = load_hardware("hardware/lab.toml")
    calibration = load_calibration("calibration/lab.toml", hardware)
    fixed = dict(heading_rad=0.0, position_uncertainty_m=0.0, heading_uncertainty_rad=0.0, clock_offset_s=0.0)
    first = replace(calibration.lidars[0], x_m=0.0, y_m=0.0, bearing_bound_rad=0.0, range_bound_m=0.0, **fixed)
    second = replace(calibration.lidars[1], x_m=float(moved * mp.cos(mp.pi / 8)), y_m=float(moved * mp.sin(mp.pi / 8)),
                     bearing_bound_rad=0.05, range_bound_m=0.05, **fixed)  # fmt: skip
    calibration = replace(calibration, max_speed_mps=v_max, lidars=(first, second) + calibration.lidars[2:])
    pipeline = LabPipeline(hardware, calibration)
    for k in range(10):
        for lidar in ("lidar1", "lidar2"):
            pipeline.process(_bar_scan(lidar, 100.0 + k, False, bar, angles))
    # Since review 9 the bar's samples here (both ends of a revolution) are two passes, and ``process``
    # takes no lone revolution while the marker set is the field: the scans' detections, as detect_bars
    # dated them when this was found (one cluster, its time the exact mean), are folded as a log.
    def folded(scan):
        a, k = scan.angles_rad[bar], int(bar.sum())
        bearing = math.atan2(float(np.sin(a).mean()), float(np.cos(a).mean()))
        time_s = math.fsum(scan.sample_times_s[bar].tolist()) / k
        detection = BarDetection(scan.lidar_id, bearing, float(np.median(scan.ranges_m[bar])) + 0.02, time_s, k)
        return pipeline.fold(scan.lidar_id, [detection])

    seen = folded(first_scan)
    (detection,) = seen.detections
    assert seen.status.ok
    # Where lidar 1 (noise-free, at the origin, heading 0) saw the marker, and where it is now.
    start = [mp.mpf(detection.range_m) * f(mp.mpf(detection.bearing_rad)) for f in (mp.cos, mp.sin)]
    step_m = moved * (1 - mp.mpf(1e-12))
    now = tuple(float(c + step_m * f(mp.pi / 8)) for c, f in zip(start, (mp.cos, mp.sin), strict=True))
    assert mp.sqrt((mp.mpf(now[0]) - start[0]) ** 2 + (mp.mpf(now[1]) - start[1]) ** 2) <= moved
    step = folded(second_scan)
    (late,) = step.detections
    dx, dy = mp.mpf(now[0]) - mp.mpf(second.x_m), mp.mpf(now[1]) - mp.mpf(second.y_m)
    assert abs(mp.atan2(dy, dx) - mp.mpf(late.bearing_rad)) <= 0.05
    assert abs(mp.sqrt(dx * dx + dy * dy) - mp.mpf(late.range_m)) <= 0.05
    assert step.status.ok
    assert exact.contains(step.state.markers[0], now)


def test_simplify_outer_raises_on_a_hexagon_of_huge_coordinates():
    """simplify_outer(4) on a valid strictly convex hexagon with x up to 9.7e299 m (outside the
    1e7 m scale the geometry promises, but ConvexPolygon accepts it) raises OverflowError:
    _outward_meet's push starts at 4 ulps of the meeting point and quadruples 40 times, the
    point becomes infinite and the exact predicate cannot convert it (hilloc/geometry/
    polygon.py, _outward_meet; predicates._exact_cross_sign). An error is not an outer set."""
    # (Since review 4 the public constructor refuses coordinates beyond 1e150 m; the hexagon is
    # made internally, as the review found it.)
    hexagon = ConvexPolygon._wrap(((-8.948851454813147e299, 0.9886866008533072),
                                   (-8.827630170397864e299, 0.556173792440811),
                                   (6.208019647654564e299, -0.9914004190181741),
                                   (9.698110921996665e299, -0.999221136241631),
                                   (7.199575225060384e299, -0.02025452595998413),
                                   (7.257262124233188e298, 0.7924962563782619)))  # fmt: skip
    assert len(hexagon) == 6 and exact.is_strictly_convex_ccw(hexagon)
    capped = hexagon.simplify_outer(4)
    assert exact.contains_all(capped, hexagon.points)

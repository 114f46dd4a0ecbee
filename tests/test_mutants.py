"""Tests that kill the mutants the mutation run left alive (``benchmarks/mutation.md``).

Each test names the mutant it kills; containment is decided exactly (``exact_oracle``:
rationals on the float vertices, mpmath at 60 digits for transcendental values), never with
a float tolerance. The survivors that no test can kill are justified in ``docs/mutation.md``.
"""

import math
from dataclasses import replace
from fractions import Fraction

import mpmath
import numpy as np
import pytest

from hilloc.calibration.fit import (
    CalibrationError,
    Samples,
    TruthTrack,
    calibrate_lidar,
    curvature_terms,
    noise_bounds,
)
from hilloc.config import load_calibration, load_hardware
from hilloc.estimators import (
    BicycleMotion,
    Detection,
    LocalizerConfig,
    OmnidirectionalMotion,
    RobotGeometry,
    SensorModel,
    SensorState,
    SetTheoreticLocalizer,
)
from hilloc.geometry import Arc, ConvexPolygon, Interval
from hilloc.geometry import interval as iv
from hilloc.geometry.arc import hull_of_arcs
from hilloc.geometry.polygon import _convex_or_hull
from hilloc.geometry.predicates import cross_sign, orient
from hilloc.live.pipeline import LabPipeline
from hilloc.perception.bar_detector import BackgroundModel, BarDetection, DetectorConfig
from hilloc.perception.sweep import SweepDetector
from hilloc.simulation import lab
from hilloc.simulation.scans import simulate_scan
from hilloc.simulation.scene import Scene, chair_leg
from hilloc.simulation.world import Pose2D

import exact_oracle as exact

MP = mpmath.mp.clone()
MP.dps = 60


# ----- interval --------------------------------------------------------------------------------
@pytest.mark.parametrize("x", [0.1, 0.5, 1.0, 2.0, -0.7, 3.0, 100.0])
def test_cos_and_sin_of_a_point_contain_the_exact_values(x):
    """Kills ``_LIBM_ULPS = 0``: libm's float cos(x) is a rounding of an irrational number, so
    the point interval [cos(x), cos(x)] misses it; the widening by ulps must hold it."""
    for func, exact_value in ((iv.cos, MP.cos(MP.mpf(x))), (iv.sin, MP.sin(MP.mpf(x)))):
        got = func(Interval.point(x))
        assert MP.mpf(got.lo) <= exact_value <= MP.mpf(got.hi), (func.__name__, x, got)


def test_an_interval_plus_a_float_holds_the_exact_sum():
    """Kills the ``_as_interval`` mutants (a float operand returned as is, or wrapped as
    ``Interval(None, x)``, ``Interval(x)``, ``Interval(float(None), x)``): a float operand is the
    point interval."""
    for got, exact_value in ((Interval(0.1, 0.2) + 0.2, Fraction(0.1) + Fraction(0.2)),
                             (Interval(0.1, 0.2) - 0.3, Fraction(0.1) - Fraction(0.3)),
                             (Interval(0.1, 0.2) * 3.0, Fraction(0.1) * 3)):  # fmt: skip
        assert Fraction(got.lo) <= exact_value <= Fraction(got.hi), got


def test_outward_rounding_is_one_ulp():
    """Kills ``_up(x, steps=2)`` (a default of two ulps): each endpoint moves exactly one ulp
    outward from its float result, no further (outer and as tight as one rounding allows)."""
    s = Interval.point(0.1) + Interval.point(0.2)
    assert s.lo == math.nextafter(0.1 + 0.2, -math.inf) and s.hi == math.nextafter(0.1 + 0.2, math.inf)


def test_division_by_an_interval_starting_at_zero_is_the_whole_line():
    """Kills ``o.lo < 0.0 <= o.hi`` in ``__truediv__``: a divisor [0, 1] holds 0, so the
    quotient is unbounded (the mutant divides by the float 0 and raises)."""
    q = Interval(1.0, 2.0) / Interval(0.0, 1.0)
    assert q.lo == -math.inf and q.hi == math.inf


def test_cos_of_a_huge_finite_interval_is_the_whole_range_at_once():
    """Kills ``... and x.hi - x.lo >= 2 pi`` in ``_periodic_range``: a finite interval wider
    than a turn must not walk its ~1e299 extrema one by one (the mutant never returns; mutmut
    counts it as a timeout)."""
    assert iv.cos(Interval(-1e300, 1e300)) == Interval(-1.0, 1.0)
    assert iv.sin(Interval(0.0, 7.0)) == Interval(-1.0, 1.0)


# ----- arc -------------------------------------------------------------------------------------
def test_an_intersection_in_two_parts_keeps_both():
    """Kills ``hull_of_arcs(parts) if ... and False`` in ``Arc.intersection``: [0, 4] and
    [3, 6.8] (wrapping to 0.517) meet in [3, 4] and [0, 0.517]; returning the first part
    alone loses the direction (4, 1) of the second (decided at 60 digits)."""
    a, b = Arc(0.0, 4.0), Arc(3.0, 3.8)
    assert len(a.intersection_parts(b)) == 2
    both = a.intersection(b)
    assert exact.direction_in_arc(4, 1, both)  # angle 0.245 rad, in the second part
    assert exact.direction_in_arc(-2, -1, both)  # angle 3.61 rad, in the first part


def test_an_arc_checks_what_it_assumes():
    """Kills ``not width >= 0 and isnan(start)`` in ``Arc.__post_init__``."""
    with pytest.raises(ValueError, match="width >= 0"):
        Arc(0.0, -1.0)
    with pytest.raises(ValueError, match="width >= 0"):
        Arc(math.nan, 1.0)


def test_hull_of_no_arcs_is_refused_by_name():
    """Kills the mutated message of ``hull_of_arcs``'s error."""
    with pytest.raises(ValueError, match="^hull_of_arcs needs at least one arc$"):
        hull_of_arcs([])


def test_hull_of_arcs_that_cover_the_circle_in_one_run_is_full():
    """Kills ``len(merged) >= 1`` in the wrap-around merge: one merged run [-3, 3.4] already
    covers the circle; the mutant pops it and indexes an empty list."""
    assert hull_of_arcs([Arc(-3.0, 3.0), Arc(-0.1, 3.5)]).is_full


def test_hull_of_two_disjoint_arcs_skips_the_largest_gap():
    """Kills the gap mutants of ``hull_of_arcs`` (the seam's 2 pi added to every gap, to none,
    or the wrap test turned into ``+ 2 pi``): the hull of [0, 0.1] and [1, 1.1] is [0, 1.1]
    (outer and tight), not the 5.4 rad the wrong gap gives."""
    hull = hull_of_arcs([Arc(0.0, 0.1), Arc(1.0, 0.1)])
    assert hull.start <= 0.0 and hull.width < 1.1 + 1e-9
    assert exact.direction_in_arc(1, 0, hull) and exact.direction_in_arc(math.cos(1.1), math.sin(1.1), hull)
    assert not exact.direction_in_arc(-1, 0, hull)


# ----- predicates ----------------------------------------------------------------------------
T = 1e-200  # products of two such differences underflow to 0; the exact determinant does not


@pytest.mark.parametrize(
    ("points", "sign"),
    [
        ((0.0, 0.0, 0.0, T, T, 0.0), -1),  # right = T*T underflows; kills "by - ay != 0", "cx - ax != 0"
        ((-T, 0.0, T, 0.0, 0.0, T), 1),  # left = 2T*T underflows; kills "bx + ax == 0"
        ((0.0, -T, T, -T, 0.0, T), 1),  # left = T*2T underflows; kills "cy + ay == 0"
        ((0.0, -T, 0.0, T, T, 0.0), -1),  # right = 2T*T underflows; kills "by + ay == 0"
        ((0.0, 0.0, 2.0**27, 2.0**27 - 1, 2.0**27 + 1, 2.0**27), 1),  # det = 1, float det = 0
    ],
)
def test_orientation_is_exact_where_floats_underflow_or_cancel(points, sign):
    """Kills the mutants of ``orient``'s both-products-zero shortcut that take an underflowed
    product for an exact zero, and ``(det > 1)`` in ``_exact_cross_sign`` (the determinant of
    the last case is exactly 1 in integer units; its float value cancels to 0)."""
    ax, ay, bx, by, cx, cy = points
    expected = (Fraction(bx) - Fraction(ax)) * (Fraction(cy) - Fraction(ay)) - (
        Fraction(by) - Fraction(ay)) * (Fraction(cx) - Fraction(ax))  # fmt: skip
    assert (expected > 0) - (expected < 0) == sign
    assert orient(ax, ay, bx, by, cx, cy) == sign
    assert cross_sign(ax, ay, bx, by, ax, ay, cx, cy) == sign


# ----- polygon -------------------------------------------------------------------------------
def test_a_vertex_on_the_clipping_line_survives_the_clip():
    """Kills ``tol = 0`` in ``ConvexPolygon.intersection``. The triangle touches the other's
    edge (0, 0)->(3, 1) at one vertex, exactly on the line (x = 3y in rationals), and is
    otherwise outside it; the float distance of that vertex comes out -8.7e-19. Without the
    clip tolerance every vertex is "outside", the clip returns the empty set, and the exact
    intersection (that vertex) is lost. The crossing points' exact nudges cannot help here:
    no edge crosses the line."""
    v = (23757 * 2.0**-20, 7919 * 2.0**-20)
    assert Fraction(v[0]) == 3 * Fraction(v[1])
    touching = ConvexPolygon([v, (v[0] + 1.0, v[1] - 1.0), (v[0], v[1] - 1.0)])
    other = ConvexPolygon([(0.0, 0.0), (3.0, 1.0), (-5.0, 10.0)])
    assert exact.intersection_vertices(touching, other)  # the exact intersection is not empty
    assert exact.contains_all(touching & other, exact.intersection_vertices(touching, other))
    assert exact.contains(touching & other, v)


def test_a_vertex_the_float_turn_misjudges_is_decided_exactly():
    """Kills ``ORIENT_FILTER * (abs(left) - abs(right))`` in ``_convex_or_hull`` (a filter that
    lets float determinants near 0 through): a -> b -> c turns right by -3.7e-18 exactly,
    but its float determinant is +1.1e-16. Kept, b would dent the polygon and lose the hull
    between a and c (their exact midpoint). ``_convex_or_hull`` is what every computed vertex
    list (clip, sum, sectors) goes through; the public constructor takes the exact hull."""
    a, b, c = (-2.097913535965039, -0.1349858161345734), (-0.24713439948545252, 0.1369188342291983), (
        1.3219407578688052, 0.36743733513817756)  # fmt: skip
    ra, rb, rc = exact.rational(a), exact.rational(b), exact.rational(c)
    assert exact.orient(ra, rb, rc) < 0
    for poly in (ConvexPolygon([a, b, c, (0.0, 5.0)]), ConvexPolygon._wrap(_convex_or_hull([a, b, c, (0.0, 5.0)]))):
        assert exact.is_strictly_convex_ccw(poly)
        assert exact.contains(poly, ((ra[0] + rc[0]) / 2, (ra[1] + rc[1]) / 2))


def test_a_disk_in_subnormal_coordinates_is_circumscribed():
    """Kills ``GUARD = 0``: at coordinates ~1e-323 the relative part of the guard underflows
    to 0 and the vertices round by up to half their spacing, so only the absolute guard keeps
    the boundary point (8, 6) (in units of the least subnormal, on the exact circle of
    radius 10) inside."""
    unit = 5e-324
    disk = ConvexPolygon.disk((0.0, 0.0), 10 * unit)
    for x, y in ((8, 6), (6, 8), (-8, 6), (-6, -8), (10, 0), (0, -10)):
        assert exact.contains(disk, (x * unit, y * unit)), (x, y)


@pytest.mark.parametrize("width", [4.5, 2 * math.pi - 1e-12])
def test_an_annular_sector_is_no_larger_than_its_outer_disk(width):
    """Kills the annular-sector mutants that add stray vertices (an inner tangent point at
    ``r / cos(t)``; past the full circle, a disk of radius 120 m, the vertex count, in place of
    r_max): outer, but within the outer disk's circumscribed polygon (a loose cap, not a
    soundness tolerance: 1 % of the area)."""
    sector = ConvexPolygon.annular_sector((0.3, -0.2), 1.0, 2.0, Arc(0.1, width))
    assert sector.area <= 1.01 * math.pi * 2.0**2


def test_the_sum_of_polygons_with_nearly_parallel_edges_holds_every_vertex_sum():
    """Kills ``_CROSS_BOUND = 0`` (hand mutant): the bottom edges of these triangles are
    parallel to ~1e-16, and the differences of their end points (across the origin) round,
    so the float cross product of the edge directions has the wrong sign. Trusted, it walks
    the edges in the wrong order and the sum misses an exact vertex sum."""
    p = ConvexPolygon([(-1.6477668772137484, 0.3835306622011221), (2.874846804307006, -0.6691431378005649),
                       (0.0, 2.0)])  # fmt: skip
    q = ConvexPolygon([(-1.1105567435974277, 0.2584907908842443), (0.7403861531772394, -0.17233068314418643),
                       (0.0, 2.0)])  # fmt: skip
    (ax, ay), (bx, by) = p.points[0], p.points[1]
    (cx, cy), (dx, dy) = q.points[0], q.points[1]
    float_cross = (bx - ax) * (dy - cy) - (by - ay) * (dx - cx)
    exact_cross = (Fraction(bx) - Fraction(ax)) * (Fraction(dy) - Fraction(cy)) - (
        Fraction(by) - Fraction(ay)) * (Fraction(dx) - Fraction(cx))  # fmt: skip
    assert float_cross != 0 and (float_cross > 0) != (exact_cross > 0)
    assert exact.contains_all(p + q, exact.sum_vertices(p, q))
    assert exact.contains_all(q + p, exact.sum_vertices(p, q))


def test_the_sum_of_two_points_holds_the_exact_sum():
    """Kills ``(err > 0) + (err < 0)`` in ``two_sum_error_sign``: 0.1 + 0.2 rounds up, so the
    exact sum is below the float one and the box must reach down (the mutant reads the
    rounding's sign as always positive)."""
    total = ConvexPolygon([(0.1, 0.2)]) + ConvexPolygon([(0.2, 0.1)])
    exact_sum = (Fraction(0.1) + Fraction(0.2), Fraction(0.2) + Fraction(0.1))
    assert exact_sum[0] < Fraction(0.1 + 0.2)
    assert exact.contains(total, exact_sum)


# ----- the late fold of the live pipeline ------------------------------------------------------
@pytest.fixture(scope="module")
def tight_lab():
    """The lab with tight bounds and well-known lidar poses: a marker set a few mm wide, far
    smaller than the 5 cm the robot drives in the lag of the late detection."""
    hardware = load_hardware("hardware/lab.toml")
    calibration = load_calibration("calibration/lab.toml", hardware)
    lidars = tuple(replace(c, bearing_bound_rad=math.radians(0.05), range_bound_m=0.002,
                           position_uncertainty_m=1e-4, heading_uncertainty_rad=math.radians(0.01))
                   for c in calibration.lidars)  # fmt: skip
    return hardware, replace(calibration, lidars=lidars)


def noiseless_detection(calibration, lidar_id, xy, t):
    c = calibration.lidar(lidar_id)
    dx, dy = xy[0] - c.x_m, xy[1] - c.y_m
    d = Detection(math.remainder(math.atan2(dy, dx) - c.heading_rad, 2 * math.pi), math.hypot(dx, dy))
    return BarDetection(lidar_id, d.bearing_rad, d.range_m, t, 5)


def test_a_late_detection_is_folded_in_at_its_own_time(tight_lab):
    """Kills deleting either ``predict(late_by)`` of ``LabPipeline._late_update``. The robot
    drives at v_max along lidar1's line of sight; the sets are pinned at t = 0.5 s, then
    lidar1's detection from t = 0 arrives (late by 0.5 s, 5 cm of motion). Without the first
    growth the old detection is intersected with the current set (empty: the robot was 5 cm
    away); without the second, the set where the robot was then is intersected with where it
    is now (empty again). Either mutant reports a violated bound where none is."""
    hardware, calibration = tight_lab
    v = calibration.max_speed_mps
    c = calibration.lidar("lidar1")
    direction = (math.cos(c.heading_rad), math.sin(c.heading_rad))

    def truth(t):
        return (c.x_m + (1.2 + v * t) * direction[0], c.y_m + (1.2 + v * t) * direction[1])

    pipeline = LabPipeline(hardware, calibration)
    for t in (0.0, 0.5):
        for lidar in ("lidar1", "lidar2", "lidar3"):
            result = pipeline.fold(lidar, [noiseless_detection(calibration, lidar, truth(t), t)])
            assert result.status.ok, result.status
    assert result.late_by_s == 0.0 and exact.contains(result.state.markers[0], truth(0.5))
    late = pipeline.fold("lidar1", [noiseless_detection(calibration, "lidar1", truth(0.0), 0.0)])
    assert 0.5 <= late.late_by_s <= 0.5 + 1e-12  # an upper bound of the lag
    assert late.status.ok and not late.reinitialized, late.status
    assert pipeline.late_updates == 1
    assert exact.contains(late.state.markers[0], truth(0.5))


# ----- the pipeline's construction and bookkeeping ---------------------------------------------
@pytest.fixture(scope="module")
def lab_files():
    hardware = load_hardware("hardware/lab.toml")
    return hardware, load_calibration("calibration/lab.toml", hardware)


def test_each_lidar_position_set_is_its_whole_uncertainty_box(lab_files):
    """Kills the box mutants of ``LabPipeline.__init__`` (``x_m + u`` or ``y_m + u`` as a lower
    bound: a segment instead of the box): the lidar may be anywhere within u of its
    calibrated position, so each corner of that box must be in its position set."""
    hardware, calibration = lab_files
    pipeline = LabPipeline(hardware, calibration)
    for k, h in enumerate(hardware.lidars):
        c = calibration.lidar(h.lidar_id)
        u = Fraction(c.position_uncertainty_m)
        position = pipeline.localizer.state.sensors[k].position
        for sx in (-1, 1):
            for sy in (-1, 1):
                assert exact.contains(position, (Fraction(c.x_m) + sx * u, Fraction(c.y_m) + sy * u)), (k, sx, sy)


def test_the_localizer_config_given_is_used(lab_files):
    """Kills dropping ``config=localizer_config``."""
    config = LocalizerConfig(max_iterations=1)
    assert LabPipeline(*lab_files, localizer_config=config).localizer.config is config


def test_scans_are_moved_onto_the_optitrack_clock(lab_files):
    """Kills ``if offset != 0.0: return scan`` in ``_corrected``: with the lidars' clock 0.35 s
    ahead, every set refers to a time inside its scan on the OptiTrack clock, never 0.35 s
    later. Also kills ``scans_learned <= background_scans`` in ``process``: exactly the
    configured number of scans is learned as background."""
    hardware, calibration = lab_files
    offset = 0.35
    shifted = replace(calibration, lidars=tuple(replace(c, clock_offset_s=offset) for c in calibration.lidars))
    scene = Scene()
    pipeline = LabPipeline(hardware, shifted, DetectorConfig(bar_radius_m=scene.bar_radius_m), background_scans=3)
    rng = np.random.default_rng(5)
    folded = 0
    for k in range(30):
        t0 = k / 5.5
        scan, _ = simulate_scan(scene, "lidar1", lab.LIDAR_POSES[0], t0, rng)
        scan = replace(scan, sample_times_s=scan.sample_times_s + offset, t_start_s=scan.t_start_s + offset,
                       t_end_s=scan.t_end_s + offset)  # fmt: skip
        result = pipeline.process(scan)
        if result is not None:
            folded += 1
            assert t0 <= result.time_s <= scan.t_end_s - offset, (t0, result.time_s)
    assert folded >= 3
    assert pipeline.backgrounds["lidar1"].scans_learned == 3


def test_a_too_late_detection_changes_nothing_but_its_count(lab_files):
    """Kills the bookkeeping mutants of the too-late branch of ``_fold`` (the step number, the
    ``reinitialized`` flag, ``steps = 1``): the result says what happened, the sets stay."""
    hardware, calibration = lab_files
    pipeline = LabPipeline(hardware, calibration, max_lag_s=0.1)
    first = pipeline.fold("lidar1", [noiseless_detection(calibration, "lidar1", (0.2, 0.3), 1.0)])
    second = pipeline.fold("lidar2", [noiseless_detection(calibration, "lidar2", (0.2, 0.3), 1.0)])
    late = pipeline.fold("lidar3", [noiseless_detection(calibration, "lidar3", (0.2, 0.3), 0.5)])
    assert (first.step, second.step, late.step) == (1, 2, 3)
    assert 0.5 <= late.late_by_s <= 0.5 + 1e-12 and late.reinitialized is False and late.status.ok
    assert late.state is second.state and late.time_s == 1.0
    assert pipeline.too_late == 1 and pipeline.steps == 3 and pipeline.reinitializations == 0


# ----- the calibration fit -------------------------------------------------------------------------
def test_the_truth_reach_between_two_frames_is_the_two_sided_motion_bound():
    """Kills ``tau0 tau1 * (t1 - t0)`` and ``/ (t1 + t0)`` in ``TruthTrack.reach``: between
    frames at 1.0 s and 1.01 s, 2.5 ms after the first, a robot at 1 m/s can be 2 v tau0 tau1 /
    (t1 - t0) = 3.75 mm from the interpolated position (a formula, compared to 1e-12)."""
    track = TruthTrack(np.array([1.0, 1.01]), np.zeros((2, 2)), max_speed_mps=1.0)
    assert track.reach(np.array([1.0025]))[0] == pytest.approx(2 * 0.0025 * 0.0075 / 0.01, rel=1e-12)
    assert track.reach(np.array([1.0, 1.01])).tolist() == [0.0, 0.0]


def test_trimmed_bounds_cover_all_but_the_trimmed_largest_errors():
    """Kills ``[+trimmed - 1]`` in ``noise_bounds`` (with one sample trimmed, the smallest
    error instead of the second largest): at the true pose, the bounds with ``trimmed = 1``
    cover every noise drawn but the largest."""
    rng = np.random.default_rng(0)
    angles, ranges = rng.uniform(-1.2, 1.2, 300), rng.uniform(1.0, 3.0, 300)
    truth = np.column_stack((ranges * np.cos(angles), ranges * np.sin(angles)))
    noise_b, noise_r = rng.uniform(-0.01, 0.01, 300), rng.uniform(-0.02, 0.02, 300)
    bearing, range_ = noise_bounds(np.zeros(3), truth, angles + noise_b, ranges + noise_r, trimmed=1)
    assert bearing >= np.sort(np.abs(noise_b))[-2] and range_ >= np.sort(np.abs(noise_r))[-2]



@pytest.mark.parametrize("nearest", [0.1, 0.3, 1.0, 3.0])
@pytest.mark.parametrize("ratio", [0.01, 0.1, 0.3, 0.49])
def test_the_curvature_terms_bound_the_second_order_change(nearest, ratio):
    """Kills ``shift^2 * (2 (nearest - shift)^2)`` (and the like) in the curvature terms of
    ``noise_bounds``: a lidar moved by ``shift`` (64 directions) sees a point ``nearest`` away
    (16 bearings) at a bearing and range that differ from their affine change by at most the
    terms (decided at 50 digits), and at ``shift`` = 1 % of the range the terms are within 1.5x
    of the largest difference seen (not loose)."""
    shift = ratio * nearest
    term_b, term_r = curvature_terms(shift, nearest)
    worst_b = worst_r = mpmath.mpf(0)
    with mpmath.workdps(50):
        for k in range(16):
            px, py = nearest * mpmath.cos(2 * mpmath.pi * k / 16), nearest * mpmath.sin(2 * mpmath.pi * k / 16)
            r = mpmath.hypot(px, py)
            for j in range(64):
                dx, dy = shift * mpmath.cos(2 * mpmath.pi * j / 64), shift * mpmath.sin(2 * mpmath.pi * j / 64)
                qx, qy = px - dx, py - dy  # the point seen from the moved lidar
                affine_b = mpmath.atan2(py, px) + (py * dx - px * dy) / r**2
                affine_r = r - (px * dx + py * dy) / r
                turn = mpmath.atan2(qy, qx) - affine_b
                worst_b = max(worst_b, abs(turn - 2 * mpmath.pi * mpmath.nint(turn / (2 * mpmath.pi))))
                worst_r = max(worst_r, abs(mpmath.hypot(qx, qy) - affine_r))
        assert mpmath.mpf(term_b) >= worst_b and mpmath.mpf(term_r) >= worst_r
        if ratio == 0.01:
            assert mpmath.mpf(term_b) <= 1.5 * worst_b and mpmath.mpf(term_r) <= 1.5 * worst_r


def test_the_range_bound_adds_the_reach_of_the_truth_the_residuals_were_taken_at():
    """Kills ``truth.at(times + offset)`` for the reach mask in ``calibrate_lidar``: a lidar at
    the origin, clock 0.08 s ahead, scans at 10 Hz with range noise within 15 mm, truth at 120 Hz
    with one frame missing at 30.1 s (so the interpolated truth there may be v_max / 120 = 4.2 mm
    off) and a 60 ms gap 0.16 s later (where the mutant looks). At 30.1 s the robot, within
    v_max of both frames around it, was 4 mm nearer the lidar than interpolated, and that
    sample's noise is 20 mm: its residual is 16 mm, and only the truth's reach makes the bound
    cover the 20 mm drawn (decided at 40 digits)."""
    v_max, offset, gap_frame = 0.5, 0.08, 30 * 120 + 12
    frames = np.arange(0, 60 * 120 + 1) / 120

    def path(t):
        r, th = 1.6 + 0.5 * np.sin(0.1 * t), 0.6 * np.sin(0.13 * t)
        return np.column_stack((r * np.cos(th), r * np.sin(th)))

    keep = np.ones(len(frames), bool)
    keep[gap_frame] = False
    keep[(frames > frames[gap_frame] + 0.13) & (frames < frames[gap_frame] + 0.19)] = False
    truth = TruthTrack(frames[keep], path(frames[keep]), max_speed_mps=v_max)
    before, after = path(frames[[gap_frame - 1, gap_frame + 1]])
    rng = np.random.default_rng(3)
    scans, largest_noise = [], mpmath.mpf(0)
    with mpmath.workdps(40):
        for i in range(1, 600):
            p, noise = path(np.array([i / 10]))[0], rng.uniform(-0.015, 0.015)
            if i == 301:  # towards the lidar as far as v_max allows from both frames around it
                towards, lo, hi = -p / np.hypot(*p), 0.0, v_max / 120
                for _ in range(60):
                    q = p + (lo + hi) / 2 * towards
                    fits = max(np.hypot(*(q - before)), np.hypot(*(q - after))) <= v_max / 120 * (1 - 1e-9)
                    lo, hi = ((lo + hi) / 2, hi) if fits else (lo, (lo + hi) / 2)
                p, noise = p + lo * towards, 0.02
            measured = float(np.hypot(*p)) + noise
            true_range = mpmath.hypot(mpmath.mpf(p[0]), mpmath.mpf(p[1]))
            largest_noise = max(largest_noise, abs(mpmath.mpf(measured) - true_range))
            bearing = math.atan2(p[1], p[0]) + rng.uniform(-0.005, 0.005)
            scans.append((i / 10 + offset, np.array([bearing]), np.array([measured])))
        fit = calibrate_lidar(Samples("lidar1", scans), truth, (0.01, -0.01, 0.005))
        assert fit.clock_offset_s == pytest.approx(offset) and largest_noise >= 0.02
        assert mpmath.mpf(fit.range_bound_m) >= largest_noise and fit.range_bound_m < 0.03


def test_a_pose_as_uncertain_as_the_nearest_range_is_refused():
    """Kills ``shift >= nearest * 2`` in ``noise_bounds``: the second-order terms of the
    bounds assume the pose is uncertain by less than half the nearest range; here it is
    uncertain by 1.3 times that range (0.16 m against 0.12 m), and the fit must refuse."""
    rng = np.random.default_rng(1)
    angles, ranges = rng.uniform(-1.2, 1.2, 30), rng.uniform(0.1, 0.6, 30)
    truth = np.column_stack((ranges * np.cos(angles), ranges * np.sin(angles)))
    bearings, measured = angles + rng.uniform(-0.5, 0.5, 30), ranges + rng.uniform(-0.2, 0.2, 30)
    with pytest.raises(CalibrationError, match="the pose is uncertain by"):
        noise_bounds(np.zeros(3), truth, bearings, measured)


# ----- the estimators' types and motion -------------------------------------------------------------
def test_a_moved_marker_widens_the_bearing_by_the_turn_from_the_nearest_range():
    """Kills ``range_m + range_bound_m`` for the nearest range and ``range_m is not None or``
    in ``Detection.widened_bounds``: a marker 0.5 +- 0.05 m away that moved 17 mm can appear
    turned by asin(0.017 / 0.45) (decided at 60 digits), no more than that is needed (the
    bearing stays constrained), and without a range the bearing is free."""
    e_a, e_r = Detection(0.3, 0.5, motion_slack_m=0.017).widened_bounds(0.01, 0.05)
    assert MP.mpf(e_a) >= MP.mpf(0.01) + MP.asin(MP.mpf(0.017) / (MP.mpf(0.5) - MP.mpf(0.05)))
    assert e_a < 0.1
    assert Fraction(e_r) >= Fraction(0.05) + Fraction(0.017)
    assert Detection(0.3, None, motion_slack_m=0.017).widened_bounds(0.01, 0.05) == (math.pi, e_r)


def test_the_bicycle_disturbance_grows_every_marker_set():
    """Kills ``disturbance_m > 1`` (a 1 cm disturbance ignored) and the mutated disk of
    ``BicycleMotion.propagate``: with the robot at rest, a point marker's set becomes the
    disturbance disk around it."""
    motion = BicycleMotion(2.5, RobotGeometry(((0.0, 0.0),)), 0.0, 0.0, disturbance_m=0.01)
    (moved,), _ = motion.propagate((ConvexPolygon([(1.0, 2.0)]),), Arc(0.0, 0.1), 0.1, (0.0, 0.0))
    for x, y in ((1.01, 2.0), (1.0, 1.99), (0.99, 2.0), (1.0, 2.01)):
        assert exact.contains(moved, (x, y)), (x, y)


def test_an_empty_intersection_of_marker_sets_names_the_set_and_the_cause():
    """Kills ``StepStatus(False, cause)`` in ``intersect_markers``; the state stays as it was."""
    field = ConvexPolygon.box(0.0, 0.0, 1.0, 1.0)
    loc = SetTheoreticLocalizer([field], [SensorState(ConvexPolygon([(0.0, -1.0)]), Arc(0.0, 0.1))],
                                [SensorModel(0.01, 0.01)], RobotGeometry(), OmnidirectionalMotion(0.1))  # fmt: skip
    before = loc.state
    status = loc.intersect_markers([ConvexPolygon.box(5.0, 5.0, 6.0, 6.0)], "a test")
    assert (status.ok, status.emptied, status.cause) == (False, "marker 0", "a test")
    assert loc.state is before


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda: BicycleMotion(2.5, RobotGeometry(), 0.0, 0.0, disturbance_m=-0.01), "e_f must be >= 0"),
        (lambda: LocalizerConfig(shrink_tolerance=1.0), "shrink_tolerance"),
        (lambda: SensorModel(math.pi / 2, 0.01), r"^SensorModel.bearing_bound_rad must be in \[0, pi/2\)"),
        (lambda: SensorModel(-0.1, 0.01), "bearing_bound_rad"),
        (lambda: SensorModel(2.0, 0.01), "bearing_bound_rad"),
        (lambda: SensorModel(0.1, -0.01), r"^SensorModel.range_bound_m must be >= 0, got -0.01$"),
        (lambda: RobotGeometry(()), "^RobotGeometry needs at least one marker$"),
        (lambda: Detection(0.0, 1.0, motion_slack_m=-1.0), "motion_slack_m"),
        (lambda: Detection(0.0, 1.0, motion_slack_m=math.inf), "motion_slack_m"),
    ],
)
def test_the_estimators_types_check_what_they_assume(make, message):
    """Kills the weakened checks (``and`` for ``or``, ``<=`` for ``<``) and the emptied
    messages of ``BicycleMotion``, ``LocalizerConfig``, ``SensorModel``, ``RobotGeometry`` and
    ``Detection``."""
    with pytest.raises(ValueError, match=message):
        make()


def test_a_star_of_left_turns_is_not_taken_for_a_convex_polygon():
    """Kills ``kernel_repair_winding_unchecked`` (and its reference twin): a pentagram turns
    left at every vertex but winds twice; the cut repair must refuse it (the caller then takes
    the exact hull), in the reference and in the kernel."""
    from hilloc.geometry import _kernels
    from hilloc.geometry.polygon import _repair_cut

    angles = [math.pi / 2 + k * 4 * math.pi / 5 for k in range(5)]
    star = [(math.cos(t), math.sin(t)) for t in angles]
    assert all(orient(*star[k - 1], *star[k], *star[(k + 1) % 5]) > 0 for k in range(5))
    assert _repair_cut(list(star), [3, 4]) is None
    status, repaired = _kernels._repair_cut(np.array(star), 5, 3, 4)
    assert status == 0 and repaired.shape[0] == 0


def test_a_disk_a_rounding_too_wide_for_the_float_test_is_judged_outside():
    """Kills ``contains_disk__mutmut_80`` (the exact fallback's r^2 |f|^2 turned into a
    quotient): a disk one ulp wider than its distance to an edge of length 2, where the float
    margin cannot decide, sticks out; and at exactly that distance it touches (inside)."""
    square = ConvexPolygon([(0.0, 0.0), (2.0, 0.0), (2.0, 2.0), (0.0, 2.0)])
    assert not square.contains_disk((1.0, 0.5), math.nextafter(0.5, 1.0))
    assert square.contains_disk((1.0, 0.5), 0.5)


def test_vertices_are_a_read_only_array_of_the_points():
    """Kills ``_wrap__mutmut_7`` (the cached array initialised to something else): a box made
    by ``_wrap`` and a kernel result both give their points as a read-only (N, 2) copy."""
    box = ConvexPolygon.box(0.0, 0.0, 1.0, 2.0)
    cut = box & ConvexPolygon.disk((1.0, 1.0), 0.8, 12)
    for poly in (box, cut):
        v = poly.vertices
        assert v.shape == (len(poly), 2) and not v.flags.writeable
        assert [tuple(p) for p in v.tolist()] == list(poly.points)


def test_an_underflowed_product_is_not_taken_for_a_collinear_turn():
    """Kills ``predicates.x_orient__mutmut_41``: both float products are zero here only because one
    underflowed (1e-200 x 2e-200), so the exact determinant (2e-400 > 0) decides, not the
    exact-zero shortcut; the kernel's twin agrees."""
    from hilloc.geometry import _kernels

    args = (1e-200, 0.0, 1e-200, 1e-200, -1e-200, 0.0)
    assert orient(*args) == 1
    assert _kernels.orient(*args) in (1, _kernels._UNDECIDED)  # 1e-200 is outside the kernels' range


def test_the_sector_gate_grows_the_sets_by_a_remote_clock_bound():
    """Kills ``pipeline._may_be_marker__mutmut_21`` (the gate's growth without the sweep's clock
    bound): with a remote node's clock off by up to 10 s, the marker may be v_max x 10 s = 1 m from
    its set, so a detection 0.9 m beside the set (far outside the bearing bound) may be the bar
    and must be kept; without the bound it is dropped."""
    hardware = load_hardware("hardware/lab.toml")
    calibration = load_calibration("calibration/lab.toml", hardware)
    pipeline = LabPipeline(hardware, calibration)
    centre = (0.0, -0.3)
    pipeline.localizer.reinitialize([ConvexPolygon.box(centre[0] - 0.01, centre[1] - 0.01,
                                                       centre[0] + 0.01, centre[1] + 0.01)])  # fmt: skip
    pipeline.time_s = 10.0
    c = calibration.lidar("lidar1")
    beside = (centre[0] + 0.9 * math.cos(math.atan2(centre[1] - c.y_m, centre[0] - c.x_m) + math.pi / 2),
              centre[1] + 0.9 * math.sin(math.atan2(centre[1] - c.y_m, centre[0] - c.x_m) + math.pi / 2))  # fmt: skip
    bearing = math.remainder(math.atan2(beside[1] - c.y_m, beside[0] - c.x_m) - c.heading_rad, 2 * math.pi)
    detection = BarDetection("lidar1", bearing, math.hypot(beside[0] - c.x_m, beside[1] - c.y_m), 10.0, 5)
    assert not pipeline._may_be_marker("lidar1", detection)  # a local lidar: provably not the marker
    pipeline._sweeps["lidar1"].time_bound_s = 10.0
    assert pipeline._may_be_marker("lidar1", detection)


# ----- the streaming detector -----------------------------------------------------------------------
def test_objects_side_by_side_across_the_beam_are_two_candidates():
    """Kills ``math.hypot(dx, )`` in ``SweepDetector._joins`` (the gap between two samples taken
    along x only): lidar1 sees the bar 1 m away straight along its local y axis and a chair leg
    1.5 m away 2 deg further round, where both samples' x in the lidar frame is nearly 0. They are
    half a metre apart: two candidates, the bar's within its bounds, not one cluster of both."""
    pose = lab.LIDAR_POSES[0]
    ahead = pose.heading + math.pi / 2

    def at(r, bearing):
        return pose.x + r * math.cos(bearing), pose.y + r * math.sin(bearing)

    bar, leg = at(1.0, ahead), at(1.5, ahead + math.radians(3.0))
    scene = Scene(robot=lambda t: Pose2D(*bar, 0.0), clutter=(chair_leg(leg),))
    empty = Scene(robot=lambda t: Pose2D(50.0, 50.0, 0.0))
    config = DetectorConfig(bar_radius_m=0.02, bearing_noise_rad=0.0, range_noise_m=0.0)
    background = BackgroundModel(config.bins)
    rng = np.random.default_rng(0)
    for k in range(3):
        background.learn(simulate_scan(empty, "lidar1", pose, k / 5.5, rng)[0])
    detector = SweepDetector("lidar1", background, config)
    found = detector.feed(simulate_scan(scene, "lidar1", pose, 3 / 5.5, rng)[0])
    found += detector.feed(simulate_scan(scene, "lidar1", pose, 4 / 5.5, rng)[0])
    near_bar = [d for d in found if abs(d.range_m - 1.0) < 0.05 and abs(math.remainder(d.bearing_rad - math.pi / 2,
                                                                                         2 * math.pi)) < 0.03]
    assert near_bar and all(abs(d.range_m - 1.0) < 0.05 or abs(d.range_m - 1.5) < 0.05 for d in found), found

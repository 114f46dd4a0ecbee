"""The compiled kernels return the reference's vertices bit for bit, and their predicates are exact.

``hilloc.geometry._kernels`` is what the localizer runs; ``hilloc.geometry.polygon`` is the
proven reference (``docs/soundness.md``). Every comparison here is of the raw float bits
(so even the sign of a zero must agree), on the adversarial generators of
``test_polygon`` and on whole localizer runs.
"""

import math
import struct
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_polygon import adversarial_clouds, cloud_pairs, sectors
from test_predicates import triples

from hilloc.geometry import Arc, ConvexPolygon, bearing_range, hull_of
from hilloc.geometry import _kernels as k
from hilloc.geometry.polygon import use_kernels

import exact_oracle as exact


def bits(points) -> list[tuple[int, int]]:
    return [(struct.pack("<d", float(x)), struct.pack("<d", float(y))) for x, y in points]


def reference(fn, *args):
    with use_kernels(False):
        return fn(*args)


def sign(x: Fraction) -> int:
    return (x > 0) - (x < 0)


@settings(max_examples=exact.examples(2000))
@given(triples())
def test_kernel_orient_is_exact(points):
    ax, ay, bx, by, cx, cy = points
    got = k.orient(ax, ay, bx, by, cx, cy)
    a, b, c = (Fraction(ax), Fraction(ay)), (Fraction(bx), Fraction(by)), (Fraction(cx), Fraction(cy))
    if got == k._UNDECIDED:
        # Only outside the expansions' exact range (the caller then runs the reference).
        assert not all(k._in_range(v) for v in points)
        return
    assert got == sign(exact.orient(a, b, c))


@st.composite
def quadruples(draw):
    """Two directions, often parallel up to rounding, at scales where the filter cannot decide."""
    scale = draw(st.sampled_from([2.0**-440, 1e-12, 1.0, 1e7, 2.0**440]))
    unit = st.floats(-1, 1, allow_nan=False)
    ax, ay, bx, by, cx, cy = (scale * draw(unit) for _ in range(6))
    t = draw(st.floats(-3, 3))
    if draw(st.booleans()):
        dx, dy = cx + t * (bx - ax), cy + t * (by - ay)
    else:
        dx, dy = scale * draw(unit), scale * draw(unit)
    return ax, ay, bx, by, cx, cy, dx, dy


@settings(max_examples=exact.examples(2000))
@given(quadruples())
def test_kernel_exact_cross_sign_agrees_with_rationals(points):
    """The expansion arithmetic itself (called directly, not only past the filter)."""
    ax, ay, bx, by, cx, cy, dx, dy = map(Fraction, points)
    want = sign((bx - ax) * (dy - cy) - (by - ay) * (dx - cx))
    got = k.exact_cross_sign(*points)
    if got == k._UNDECIDED:
        assert not all(k._in_range(v) for v in points)
        return
    assert got == want
    assert k.cross_sign(*points) == want


def test_kernel_predicates_give_up_outside_the_exact_range():
    tiny = 1e-300
    assert k.exact_cross_sign(0.0, 0.0, tiny, tiny, 0.0, 0.0, 2 * tiny, 2 * tiny) == k._UNDECIDED
    # and the polygon falls back on the reference, which decides it exactly
    square = ConvexPolygon([(0.0, 0.0), (tiny, 0.0), (tiny, tiny), (0.0, tiny)])
    assert exact.contains_all(square & square, [exact.rational(p) for p in square.points])


@settings(max_examples=exact.examples(300))
@given(adversarial_clouds())
def test_hull_matches_the_reference(points):
    ref = reference(ConvexPolygon, points)
    status, got = k.convex_hull(np.array(points, dtype=float))
    if status == k.DONE:
        assert bits(got.tolist()) == bits(ref.points)
    status, got = k.convex_or_hull(np.array(points, dtype=float))
    if status == k.DONE:
        from hilloc.geometry.polygon import _convex_or_hull

        assert bits(got.tolist()) == bits(_convex_or_hull([tuple(p) for p in points]))


@settings(max_examples=exact.examples(300))
@given(cloud_pairs())
def test_intersection_sum_and_bearings_match_the_reference(pair):
    a, b = (reference(ConvexPolygon, pts) for pts in pair)
    for p, q in ((a, b), (b, a)):
        if len(p) >= 3 and len(q) >= 3:
            status, got = k.intersection(p._coords(), q._coords())
            if status == k.DONE:
                assert bits(got.tolist()) == bits(reference(p.intersection, q).points)
        if len(p) >= 2 or len(q) >= 2:
            status, got = k.minkowski(p._coords(), q._coords())
            if status == k.DONE:
                assert bits(got.tolist()) == bits(reference(p.minkowski, q).points)
        status, full, start, end = k.bearing_range(p._coords(), q._coords())
        if status == k.DONE:
            want = reference(bearing_range, p, q)
            got_arc = Arc(0.0, 2 * math.pi) if full else Arc.from_bounds(start, end)
            assert (got_arc.is_full and want.is_full) or bits([(got_arc.start, got_arc.width)]) == bits(
                [(want.start, want.width)]
            )
    parts = [a, b]
    status, got = k.convex_hull(np.concatenate([p._coords() for p in parts]))
    if status == k.DONE:
        assert bits(got.tolist()) == bits(reference(hull_of, parts).points)


@settings(max_examples=exact.examples(300))
@given(sectors())
def test_curved_constructors_match_the_reference(sector):
    centre, r_min, r_max, arc, step = sector
    ref = reference(ConvexPolygon.annular_sector, centre, r_min, r_max, arc, step)
    assert bits(ConvexPolygon.annular_sector(centre, r_min, r_max, arc, step).points) == bits(ref.points)
    ref_disk = reference(ConvexPolygon.disk, centre, r_max, 12)
    assert bits(ConvexPolygon.disk(centre, r_max, 12).points) == bits(ref_disk.points)


def test_the_kernels_run_on_ordinary_sets():
    """The comparisons above are not vacuous: on ordinary sets no kernel gives up."""
    a = ConvexPolygon.disk((0.3, -0.2), 0.5, 16)
    b = ConvexPolygon.annular_sector((2.0, 1.0), 1.5, 2.5, Arc.from_bounds(3.0, 3.6))
    c = ConvexPolygon.box(-1.0, -1.0, 0.25, 0.25)
    for p, q in ((a, b), (b, c), (a, c)):
        assert k.intersection(p._coords(), q._coords())[0] == k.DONE
        assert k.minkowski(p._coords(), q._coords())[0] == k.DONE
        assert k.bearing_range(p._coords(), q._coords())[0] == k.DONE
    assert bits((a & c).points) == bits(reference(a.intersection, c).points)
    assert not (a & c).is_empty and not (a + b).is_empty
    assert k.disk_points(0.3, -0.2, 0.52, 16, 2 * math.pi / 16)[0] == k.DONE
    assert k.sector_points(2.0, 1.0, 2.5, 1.5, 3.0, 0.6, 12, 0.05, 2.5004, True)[0] == k.DONE
    assert k.sector_points(2.0, 1.0, 2.5, -1.0, 3.0, 4.0, 80, 0.05, 2.5004, False)[0] == k.DONE


@settings(max_examples=exact.examples(300))
@given(adversarial_clouds())
def test_area_and_bounds_match_the_reference(points):
    """Area decides when the update stops refining; it must be the reference's to the bit."""
    from hilloc.geometry.polygon import _signed_area

    poly = reference(ConvexPolygon, points)
    if len(poly) >= 3:
        assert bits([(k.signed_area(poly._coords()), 0.0)]) == bits([(_signed_area(poly.points), 0.0)])
    xs, ys = [p[0] for p in poly.points], [p[1] for p in poly.points]
    assert bits([k.bounds(poly._coords())[:2], k.bounds(poly._coords())[2:]]) == bits(
        [(min(xs), min(ys)), (max(xs), max(ys))]
    )


def _run_lab(steps: int) -> list:
    from hilloc.simulation import lab
    from hilloc.simulation.world import detect, omni_walk

    rng = np.random.default_rng(5)
    loc = lab.localizer()
    path = omni_walk((0.15, -0.65), steps, lab.SCAN_PERIOD_S, lab.MAX_SPEED_MPS, lab.DRIVE_REGION, rng)
    states = []
    for step in range(1, steps + 1):
        det = detect(lab.LIDAR_POSES[step % 3], path[step], lab.BEARING_BOUND_RAD, lab.RANGE_BOUND_M, rng)
        loc.predict(lab.SCAN_PERIOD_S)
        assert loc.update({step % 3: [det]}).ok
        state = loc.state
        states.append([bits(p.points) for p in state.markers] + [bits(s.position.points) for s in state.sensors]
                      + [bits([(state.heading.start, state.heading.width)])])  # fmt: skip
    return states


def test_a_lab_run_is_the_same_with_and_without_kernels():
    """Whole localizer steps, every set compared bit for bit over 150 steps."""
    compiled = _run_lab(150)
    with use_kernels(False):
        pure = _run_lab(150)
    assert compiled == pure


@pytest.mark.parametrize("steps", [25])
def test_a_valet_run_is_the_same_with_and_without_kernels(steps):
    """Latent correspondence over 21 cameras: every marker set bit for bit."""
    from hilloc.simulation.vehicle import VehicleScenario, car_geometry, parking_lot_cameras
    from hilloc.simulation.world import Pose2D

    def run():
        scenario = VehicleScenario(parking_lot_cameras(), car_geometry(), Pose2D(-8.0, -8.0, 0.0), seed=2)
        loc = scenario.localizer()
        out = []
        for _ in range(steps):
            control = scenario.step(2.0, math.atan(2.1 / 8.0))
            loc.predict(scenario.dt_s, control)
            assert loc.update(scenario.detections()).ok
            out.append([bits(p.points) for p in loc.state.markers])
        return out

    compiled = run()
    with use_kernels(False):
        pure = run()
    assert compiled == pure


def test_edge_lengths_outside_the_plain_range_are_scaled_and_close():
    """The scaled branch of ``_edge_length`` (squares that would under- or overflow): within 2 ulps
    of the exact length (60 digits), and the kernel's the reference's to the bit."""
    import mpmath

    from hilloc.geometry.polygon import _edge_length

    for ex, ey in ((1e-160, 3e-161), (-2.5e-170, 1e-169), (0.0, -4e-200), (1.5e150, -7e149), (3e152, 3e152),
                   (1e-300, 0.0), (1e149, 2e149)):  # fmt: skip
        got = _edge_length(ex, ey)
        assert bits([(got, 0.0)]) == bits([(k.edge_length(ex, ey), 0.0)])
        with mpmath.workdps(60):
            exact_length = mpmath.sqrt(mpmath.mpf(ex) ** 2 + mpmath.mpf(ey) ** 2)
            assert abs(mpmath.mpf(got) - exact_length) <= 2 * mpmath.mpf(math.ulp(got))

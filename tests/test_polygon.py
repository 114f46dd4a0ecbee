"""Convex polygons: every result convex, CCW and a superset of the exact set, decided exactly.

The oracle (``exact_oracle``) works in rationals on the float vertices; the generators
include the adversarial corners: coordinates up to 1e7 m, sets down to 1e-9 m, slivers,
collinear and duplicate points, arcs within 1e-6 (and 1e-12) of pi and of 2 pi.
"""

import math

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from hilloc.geometry import Arc, ConvexPolygon, bearing_range, hull_of
from hilloc.geometry.polygon import GUARD

import exact_oracle as exact

coords = st.floats(-5, 5, allow_nan=False)
clouds = st.lists(st.tuples(coords, coords), min_size=3, max_size=14)


@st.composite
def adversarial_clouds(draw):
    """Point clouds anywhere up to 1e7 m, of any size down to 1e-9 m, slivers and duplicates."""
    offset = draw(st.sampled_from([0.0, 1.0, 1e3, 5e6, 1e7, -1e7]))
    size = draw(st.sampled_from([1e-9, 1e-6, 1e-3, 1.0, 10.0]))
    kind = draw(st.sampled_from(["random", "sliver", "collinear", "duplicates"]))
    n = draw(st.integers(3, 12))
    unit = st.floats(-1, 1, allow_nan=False)
    pts = [(draw(unit), draw(unit)) for _ in range(n)]
    if kind == "sliver":
        angle = draw(st.floats(0, math.pi))
        c, s = math.cos(angle), math.sin(angle)
        pts = [(c * u - s * v * 1e-9, s * u + c * v * 1e-9) for u, v in pts]
    elif kind == "collinear":
        pts = [(u, 0.5 * u) for u, _ in pts] + pts[:1]
    elif kind == "duplicates":
        pts = pts[:3] * 3
    ox = offset * draw(st.sampled_from([1.0, -1.0]))
    oy = offset * draw(st.sampled_from([1.0, -1.0, 0.3]))
    return [(ox + size * u, oy + size * v) for u, v in pts]


@st.composite
def cloud_pairs(draw):
    """Two clouds near each other (so that they overlap often), at any scale."""
    a = draw(adversarial_clouds())
    cx, cy = np.mean(a, axis=0)
    spread = max(max(abs(x - cx), abs(y - cy)) for x, y in a) + 1e-9
    shift = draw(st.tuples(st.floats(-1.5, 1.5), st.floats(-1.5, 1.5)))
    scale = draw(st.floats(0.2, 2.0))
    unit = st.floats(-1, 1, allow_nan=False)
    m = draw(st.integers(3, 10))
    b = [(cx + spread * (shift[0] + scale * draw(unit)), cy + spread * (shift[1] + scale * draw(unit)))
         for _ in range(m)]  # fmt: skip
    return a, b


def test_oracle_can_fail():
    """The oracle says no to a point one ulp outside, and to a polygon with a reflex vertex."""
    box = ConvexPolygon([(0, 0), (1, 0), (1, 1), (0, 1)])
    assert exact.contains(box, (1.0, 0.5)) and not exact.contains(box, (math.nextafter(1.0, 2), 0.5))
    dented = ConvexPolygon._wrap(((0.0, 0.0), (1.0, 0.0), (0.5, 0.1), (1.0, 1.0), (0.0, 1.0)))
    assert not exact.is_strictly_convex_ccw(dented)


@settings(max_examples=exact.examples(200))
@given(adversarial_clouds())
def test_hull_is_exact_convex_and_contains_its_points(points):
    p = ConvexPolygon(points)
    assert exact.is_strictly_convex_ccw(p)
    assert exact.contains_all(p, points)
    assert set(p.points) <= set(points)


@settings(max_examples=exact.examples(300))
@given(cloud_pairs())
def test_intersection_contains_the_exact_intersection(pair):
    p, q = ConvexPolygon(pair[0]), ConvexPolygon(pair[1])
    ours = p & q
    assert exact.is_strictly_convex_ccw(ours)
    if len(p) >= 3 and len(q) >= 3:
        assert exact.contains_all(ours, exact.intersection_vertices(p, q))
    else:
        # Degenerate operands: the points of one in the other must survive.
        for a, b in ((p, q), (q, p)):
            assert exact.contains_all(ours, [v for v in a.points if exact.contains(b, v)])


@settings(max_examples=exact.examples(300))
@given(cloud_pairs())
def test_minkowski_contains_every_vertex_sum(pair):
    p, q = ConvexPolygon(pair[0]), ConvexPolygon(pair[1])
    ours = p + q
    assert exact.is_strictly_convex_ccw(ours)
    assert exact.contains_all(ours, exact.sum_vertices(p, q))


@given(clouds, clouds)
def test_intersection_and_sum_are_tight(a, b):
    """Outer, but not loose: areas match shapely's to well under the guard (areas are float
    sums, compared loosely; soundness is decided by the exact tests above)."""
    p, q = ConvexPolygon(a), ConvexPolygon(b)
    if len(p) >= 3 and len(q) >= 3:
        exact_area = shapely.Polygon(p.vertices).intersection(shapely.Polygon(q.vertices)).area
        assert (p & q).area == pytest.approx(exact_area, rel=1e-9, abs=1e-9)
        sums = (p.vertices[:, None, :] + q.vertices[None, :, :]).reshape(-1, 2)
        assert (p + q).area == pytest.approx(shapely.MultiPoint(sums).convex_hull.area, rel=1e-9, abs=1e-12)


def test_minkowski_starts_at_the_lowest_vertex():
    """Issue 9, hole 1: a half-turn arc polygon whose least-direction edge does not start at
    its lowest vertex; the sum used to come out translated by the arc's diameter."""
    arc = Arc.from_bounds(-0.5 * math.pi + 1e-9, 0.5 * math.pi - 1e-9)
    ring = ConvexPolygon.annular_sector((0.0, 0.0), 1.0, 1.0, arc, math.radians(3))
    assert exact.is_strictly_convex_ccw(ring)
    square = ConvexPolygon([(0, 0), (1, 0), (1, 1), (0, 1)])
    total = square + ring
    assert exact.contains_all(total, exact.sum_vertices(square, ring))
    assert exact.contains_all(ring + square, exact.sum_vertices(square, ring))


def test_public_constructor_repairs_a_non_convex_or_clockwise_list():
    clockwise = ConvexPolygon([(0, 0), (0, 1), (1, 1), (1, 0)])
    dented = ConvexPolygon([(0, 0), (1, 0), (0.5, 0.1), (1, 1), (0, 1)])
    for p in (clockwise, dented):
        assert exact.is_strictly_convex_ccw(p)
        assert exact.contains_all(p, [(0, 0), (1, 0), (1, 1), (0, 1)])
    with pytest.raises(ValueError, match="finite"):
        ConvexPolygon([(0, 0), (1, math.nan), (1, 1)])


def test_overlapping_collinear_segments_keep_their_overlap():
    """Issue 9, hole 7: two collinear segments overlap in a segment, not in one point."""
    a = ConvexPolygon([(0.0, 0.0), (2.0, 1.0)])
    b = ConvexPolygon([(1.0, 0.5), (3.0, 1.5)])
    ours = a & b
    assert exact.contains_all(ours, [(1.0, 0.5), (2.0, 1.0), (1.5, 0.75)])


def test_large_coordinates_keep_a_bulge_and_a_vertex():
    """Issue 9, hole 5: at 1e6-5e6 m a 1 um bulge survived no clean-up, nor a true vertex
    of a sum of near-parallel edges; decided exactly."""
    x0 = 1e6
    bulge = [(x0, 0.0), (x0 + 1.0, 0.0), (x0 + 2.0, 1e-6), (x0 + 3.0, 0.0), (x0 + 3.0, 1.0), (x0, 1.0)]
    assert exact.contains_all(ConvexPolygon(bulge), bulge)
    big = ConvexPolygon([(5e6, 5e6), (5e6 + 10, 5e6 + 1e-5), (5e6 + 10, 5e6 + 10), (5e6, 5e6 + 10)])
    thin = ConvexPolygon([(0, 0), (10, 0), (10, 1e-9), (0, 1e-9)])
    assert exact.contains_all(big + thin, exact.sum_vertices(big, thin))
    assert exact.contains_all(big & (big + thin), exact.intersection_vertices(big, big + thin))


@st.composite
def sectors(draw):
    """Arcs of any width, with the adversarial ones (within 1e-6 and 1e-12 of pi and 2 pi),
    centres up to 1e7 m, radii from 1e-9 m."""
    centre_scale = draw(st.sampled_from([0.0, 3.0, 1e4, 1e7]))
    centre = (centre_scale * draw(st.floats(-1, 1)), centre_scale * draw(st.floats(-1, 1)))
    r_max = draw(st.sampled_from([1e-9, 1e-3, 1.0, 5.0, 30.0]))
    r_min = r_max * draw(st.sampled_from([-0.5, 0.0, 0.5, 0.99, 1.0]))
    width = draw(st.one_of(
        st.floats(0, 2 * math.pi),
        st.sampled_from([0.0, math.pi - 1e-6, math.pi - 1e-12, math.pi, math.pi + 1e-12,
                         2 * math.pi - 1e-6, 2 * math.pi - 1e-12]),
    ))  # fmt: skip
    start = draw(st.one_of(st.floats(-4, 4), st.sampled_from([-math.pi, math.pi, 0.5 * math.pi])))
    step = draw(st.sampled_from([math.radians(3), math.radians(20)]))
    return centre, r_min, r_max, Arc.from_bounds(start, start + width), step


@settings(max_examples=exact.examples(200))
@given(sectors())
def test_annular_sector_contains_the_curved_set(sector):
    """Points of the exact (annular) sector, boundary included, lie in the polygon, exactly."""
    centre, r_min, r_max, arc, step = sector
    poly = ConvexPolygon.annular_sector(centre, r_min, r_max, arc, step)
    assert exact.is_strictly_convex_ccw(poly)
    samples = exact.sector_samples(centre, r_min, r_max, arc, 24)
    assert exact.contains_all(poly, samples)


def test_near_half_turn_sector_then_sum_stays_sound():
    """Issue 9, hole 1 end to end: a near-half-turn ring arc summed with a set."""
    for width in (math.pi - 2e-9, math.pi - 1e-12, math.pi + 1e-12):
        arc = Arc.from_bounds(0.3, 0.3 + width)
        ring = ConvexPolygon.annular_sector((0.0, 0.0), 1.0, 1.0, arc)
        marker = ConvexPolygon.box(2.0, 2.0, 2.01, 2.01)
        total = marker + ring
        ring_points = exact.sector_samples((0.0, 0.0), 1.0, 1.0, arc, 16)
        sums = [(x + u, y + v) for x, y in marker.points for u, v in ring_points]
        assert exact.contains_all(total, sums)


def test_sector_polygon_is_close_to_the_sector():
    """Outer, but not loose: the area exceeds the convex hull of the sector by < 1 %."""
    arc = Arc.around(0.3, math.radians(8.55))
    poly = ConvexPolygon.annular_sector((0, 0), 1.0 - 0.073, 1.0 + 0.073, arc)
    t = np.linspace(arc.start, arc.hi, 2000)
    ring = np.concatenate(
        [
            np.column_stack((1.073 * np.cos(t), 1.073 * np.sin(t))),
            np.column_stack((0.927 * np.cos(t), 0.927 * np.sin(t))),
        ]
    )
    hull_area = shapely.MultiPoint(ring).convex_hull.area
    assert hull_area <= poly.area <= 1.01 * hull_area


def test_disk_is_circumscribed():
    d = ConvexPolygon.disk((1, 2), 0.5, 8)
    assert exact.contains_all(d, exact.sector_samples((1, 2), 0.0, 0.5, Arc(-math.pi, 2 * math.pi), 200))
    assert d.area == pytest.approx(8 * 0.5**2 * math.tan(math.pi / 8), rel=1e-6)


def test_box_is_widened_by_the_guard_at_any_scale():
    for x in (0.0, 1e7):
        box = ConvexPolygon.box(x, 0.0, x + 1.0, 1.0)
        assert exact.contains_all(box, [(x, 0.0), (x + 1.0, 1.0)])
        assert box.bounds[0] < x and box.bounds[0] >= x - 2 * GUARD - 1e-7


@settings(max_examples=exact.examples(200))
@given(cloud_pairs(), st.integers(0, 2**31))
def test_bearing_range_contains_every_direction(pair, seed):
    """Every direction between the two sets, from exact vertex differences and interior points."""
    p, q = ConvexPolygon(pair[0]), ConvexPolygon(pair[1])
    arc = bearing_range(p, q)
    if arc.is_full:
        return
    # The difference set misses the origin, exactly (else the arc must be full).
    diff = exact.hull(exact.sum_vertices(q, -p))
    assert not exact.contains(ConvexPolygon([(float(x), float(y)) for x, y in diff]), (0, 0)) or len(diff) < 3
    rng = np.random.default_rng(seed)
    pts_p = rng.dirichlet(np.ones(len(p)), 50) @ p.vertices
    pts_q = rng.dirichlet(np.ones(len(q)), 50) @ q.vertices
    for x, y in np.concatenate([pts_q - pts_p, (q.vertices[:, None, :] - p.vertices[None, :, :]).reshape(-1, 2)]):
        if x != 0 or y != 0:
            assert math.atan2(y, x) in arc


@settings(max_examples=exact.examples(200))
@given(cloud_pairs())
def test_bearing_range_contains_the_exact_directions(pair):
    """Every exact vertex difference's direction is in the arc, decided at 60 digits; at 1e7 m
    the float differences of nearby sets carry direction errors of ~1e-6 rad."""
    p, q = ConvexPolygon(pair[0]), ConvexPolygon(pair[1])
    arc = bearing_range(p, q)
    for (ux, uy) in map(exact.rational, p.points):
        for (wx, wy) in map(exact.rational, q.points):
            if (wx, wy) != (ux, uy):
                assert exact.direction_in_arc(wx - ux, wy - uy, arc)


def test_bearing_range_with_coincident_centroids_is_full():
    """Issue 9, hole 3: a point sensor at the centre of a field (centroids coincide)."""
    field = ConvexPolygon.box(-1.0, -1.0, 1.0, 1.0)
    sensor = ConvexPolygon([(0.0, 0.0)])
    assert bearing_range(sensor, field).is_full
    assert bearing_range(field, sensor).is_full
    inside = ConvexPolygon.box(-0.1, -0.1, 0.1, 0.1)
    assert bearing_range(inside, field).is_full
    touching = ConvexPolygon([(1.0, 0.0)])
    assert bearing_range(touching, field).is_full
    # The reviewer's case: no vertex down-left of the centroid, every atan2(+-0, +0) was 0.
    triangle = ConvexPolygon([(1.0, 1.0), (-2.0, 0.0), (1.0, -1.0)])
    assert bearing_range(sensor, triangle).is_full


def test_bearing_range_is_full_when_sets_touch_or_overlap():
    a = ConvexPolygon.box(0, 0, 1, 1)
    assert bearing_range(a, ConvexPolygon.box(0.5, 0.5, 2, 2)).is_full
    assert bearing_range(a, ConvexPolygon.box(1, 0, 2, 1)).is_full
    far = bearing_range(a, ConvexPolygon.box(10, 0, 11, 1))
    assert not far.is_full and 0.0 in far and far.width < 0.25


def test_bearing_range_across_the_seam():
    a = ConvexPolygon.box(0, -0.1, 0.2, 0.1)
    behind = bearing_range(a, ConvexPolygon.box(-5, -0.5, -4, 0.5))
    assert math.pi in behind and -math.pi in behind and 0.0 not in behind


@settings(max_examples=exact.examples(200))
@given(adversarial_clouds(), st.integers(4, 8))
def test_simplify_outer_contains_and_caps(points, cap):
    centre = points[0]
    p = ConvexPolygon.disk(centre, 1.0, 40) & ConvexPolygon(points + [(centre[0] + 3, centre[1] + 1)])
    s = p.simplify_outer(cap)
    assert exact.is_strictly_convex_ccw(s)
    assert exact.contains_all(s, p.points)
    assert len(s) <= cap or len(s) == len(p)


def test_simplify_outer_reaches_its_cap_on_a_disk():
    s = ConvexPolygon.disk((1e6, -1e6), 2.0, 64).simplify_outer(8)
    assert len(s) == 8


def test_hull_of_polygons():
    parts = [ConvexPolygon.box(0, 0, 1, 1), ConvexPolygon.box(2, 0, 3, 1), ConvexPolygon.empty()]
    h = hull_of(parts)
    assert h.area == pytest.approx(3.0, rel=1e-6)
    assert exact.contains_all(h, [v for p in parts for v in p.points])


def test_contains_is_exact_and_contains_disk_judges():
    box = ConvexPolygon([(0, 0), (1, 0), (1, 1), (0, 1)])
    assert box.contains((1.0, 1.0)) and not box.contains((1.0, math.nextafter(1.0, 2)))
    assert box.contains_disk((0.5, 0.5), 0.5)
    assert not box.contains_disk((0.5, 0.5), 0.5 + 1e-6)


def test_bad_arguments_are_named():
    with pytest.raises(ValueError, match="radius"):
        ConvexPolygon.disk((0, 0), -1)
    with pytest.raises(ValueError, match="r_max"):
        ConvexPolygon.annular_sector((0, 0), 2, 1, Arc.around(0, 0.1))
    with pytest.raises(ValueError, match="xmin"):
        ConvexPolygon.box(1, 0, 0, 1)

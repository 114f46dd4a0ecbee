"""Convex polygons: exact where they can be (checked against shapely), outer where they approximate."""

import math

import numpy as np
import pytest
import shapely
from hypothesis import given
from hypothesis import strategies as st

from hilloc.geometry import Arc, ConvexPolygon, bearing_range, hull_of

coords = st.floats(-5, 5, allow_nan=False)
clouds = st.lists(st.tuples(coords, coords), min_size=3, max_size=14)


def polygon(points) -> ConvexPolygon:
    return ConvexPolygon.hull(points)


def as_shapely(p: ConvexPolygon):
    return shapely.Polygon(p.vertices) if len(p) >= 3 else shapely.MultiPoint(p.vertices).convex_hull


@given(clouds, clouds)
def test_intersection_matches_shapely(a, b):
    p, q = polygon(a), polygon(b)
    exact = as_shapely(p).intersection(as_shapely(q))
    ours = p & q
    assert ours.area == pytest.approx(exact.area, abs=1e-9)
    # outer: every vertex of the exact intersection is in ours (within rounding)
    for x, y in shapely.get_coordinates(exact):
        assert ours.contains((x, y), tol=1e-9) or exact.area < 1e-12


@given(clouds, clouds)
def test_minkowski_matches_hull_of_vertex_sums(a, b):
    p, q = polygon(a), polygon(b)
    sums = (p.vertices[:, None, :] + q.vertices[None, :, :]).reshape(-1, 2)
    exact = shapely.MultiPoint(sums).convex_hull
    ours = p + q
    assert ours.area == pytest.approx(exact.area, rel=1e-9, abs=1e-9)
    assert ours.contains_points(sums, tol=1e-9).all()


@given(clouds)
def test_hull_area_and_containment(a):
    p = polygon(a)
    assert p.area == pytest.approx(shapely.MultiPoint(a).convex_hull.area, abs=1e-9)
    assert p.contains_points(np.array(a), tol=1e-9).all()


def test_disjoint_and_degenerate_cases():
    a = ConvexPolygon.box(0, 0, 1, 1)
    b = ConvexPolygon.box(2, 2, 3, 3)
    assert (a & b).is_empty
    touching = a & ConvexPolygon.box(1, 0, 2, 1)
    assert not touching.is_empty and touching.area < 1e-8
    point = ConvexPolygon([(0.5, 0.5)])
    assert (a & point).points == ((0.5, 0.5),)
    segment = ConvexPolygon([(-1, 0.5), (2, 0.5)])
    clipped = a & segment
    xs = sorted(x for x, _ in clipped.points)
    assert xs[0] == pytest.approx(0, abs=1e-8) and xs[-1] == pytest.approx(1, abs=1e-8)
    assert ConvexPolygon.empty().is_empty and (a & ConvexPolygon.empty()).is_empty


@st.composite
def sectors(draw):
    r_min = draw(st.floats(-0.5, 3.0))
    r_max = draw(st.floats(max(r_min, 0.0), 4.0))
    start = draw(st.floats(-4, 4))
    width = draw(st.floats(0, 2 * math.pi))
    return r_min, r_max, Arc.from_bounds(start, start + width), (draw(coords), draw(coords))


@given(sectors(), st.integers(0, 2**31))
def test_annular_sector_contains_the_curved_set(sector, seed):
    """Points sampled from the exact (annular) sector, boundary included, lie in the polygon."""
    r_min, r_max, arc, centre = sector
    rng = np.random.default_rng(seed)
    poly = ConvexPolygon.annular_sector(centre, r_min, r_max, arc, max_step_rad=math.radians(5))
    lo = max(r_min, 0.0)
    n = 400
    t = arc.start + rng.uniform(0, 1, n) * arc.width
    r = rng.uniform(lo, r_max, n)
    # The boundary: both arcs and both radial edges, where an inscribed polygon would fail.
    t = np.concatenate(
        [
            t,
            arc.start + np.linspace(0, arc.width, 100),
            arc.start + np.linspace(0, arc.width, 100),
            np.full(50, arc.start),
            np.full(50, arc.hi),
        ]
    )
    r = np.concatenate(
        [r, np.full(100, r_max), np.full(100, lo), np.linspace(lo, r_max, 50), np.linspace(lo, r_max, 50)]
    )
    pts = np.column_stack((centre[0] + r * np.cos(t), centre[1] + r * np.sin(t)))
    # Outer up to the documented rounding tolerance (1e-12 of the coordinates' scale).
    assert poly.contains_points(pts, tol=1e-11).all()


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
    t = np.linspace(0, 2 * math.pi, 1000)
    assert d.contains_points(np.column_stack((1 + 0.5 * np.cos(t), 2 + 0.5 * np.sin(t)))).all()
    assert d.area == pytest.approx(8 * 0.5**2 * math.tan(math.pi / 8), rel=1e-6)


@given(clouds, st.tuples(coords, coords), st.integers(0, 2**31))
def test_bearing_range_contains_every_direction(a, shift, seed):
    p = polygon(a)
    q = polygon(np.array(a) * 0.3 + np.array(shift) * 3)
    arc = bearing_range(p, q)
    rng = np.random.default_rng(seed)
    pts_p = rng.dirichlet(np.ones(len(p)), 100) @ p.vertices
    pts_q = rng.dirichlet(np.ones(len(q)), 100) @ q.vertices
    d = pts_q - pts_p
    assert all(math.atan2(y, x) in arc for x, y in d)
    for x, y in (q.vertices[:, None, :] - p.vertices[None, :, :]).reshape(-1, 2):
        assert math.atan2(y, x) in arc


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


@given(clouds, st.integers(4, 8))
def test_simplify_outer_contains_and_caps(a, cap):
    p = ConvexPolygon.disk((0, 0), 1.0, 40) & polygon(a)
    s = p.simplify_outer(cap)
    assert len(s) <= max(cap, 3) or len(p) <= cap
    assert s.contains_points(p.vertices, tol=1e-9).all()


def test_hull_of_polygons():
    h = hull_of([ConvexPolygon.box(0, 0, 1, 1), ConvexPolygon.box(2, 0, 3, 1), ConvexPolygon.empty()])
    assert h.area == pytest.approx(3.0, rel=1e-6)


def test_contains_disk_is_exact():
    box = ConvexPolygon.box(0, 0, 1, 1)
    assert box.contains_disk((0.5, 0.5), 0.5)
    assert not box.contains_disk((0.5, 0.5), 0.5 + 1e-6)


def test_bad_arguments_are_named():
    with pytest.raises(ValueError, match="radius"):
        ConvexPolygon.disk((0, 0), -1)
    with pytest.raises(ValueError, match="r_max"):
        ConvexPolygon.annular_sector((0, 0), 2, 1, Arc.around(0, 0.1))
    with pytest.raises(ValueError, match="xmin"):
        ConvexPolygon.box(1, 0, 0, 1)

"""The q-relaxed polygon update: all points of the prior inside all but at most q constraints are kept."""

import math
from fractions import Fraction

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from hilloc.estimators.qrelaxed import qrelaxed_intersection, sensor_constraint
from hilloc.estimators.types import Detection, SensorModel, SensorState
from hilloc.geometry import Arc, ConvexPolygon


def exactly_inside(poly: ConvexPolygon, x: float, y: float) -> bool:
    """Point in a counter-clockwise convex polygon, decided with Fractions on the float vertices."""
    pts = [(Fraction(a), Fraction(b)) for a, b in poly.points]
    if len(pts) < 3:
        return False
    px, py = Fraction(x), Fraction(y)
    for (ax, ay), (bx, by) in zip(pts, pts[1:] + pts[:1], strict=True):
        if (bx - ax) * (py - ay) - (by - ay) * (px - ax) < 0:
            return False
    return True


@st.composite
def polygons(draw):
    cx, cy = draw(st.floats(-2, 2)), draw(st.floats(-2, 2))
    pts = [(cx + draw(st.floats(-1.5, 1.5)), cy + draw(st.floats(-1.5, 1.5))) for _ in range(5)]
    return ConvexPolygon.hull(pts)


@settings(max_examples=150)
@given(polygons(), st.lists(polygons(), min_size=2, max_size=4), st.integers(0, 3),
       st.lists(st.tuples(st.floats(-4, 4), st.floats(-4, 4)), min_size=30, max_size=30))  # fmt: skip
def test_points_in_all_but_q_constraints_are_kept(prior, constraints, q, points):
    result = qrelaxed_intersection(prior, constraints, q)
    for x, y in points:
        if not exactly_inside(prior, x, y):
            continue
        hits = sum(exactly_inside(c, x, y) for c in constraints)
        if hits >= len(constraints) - q:
            assert exactly_inside(result, x, y) or _on_degenerate(result, x, y)


def _on_degenerate(poly, x, y):
    return len(poly.points) < 3 and any(p == (x, y) for p in poly.points)


def test_q_zero_is_the_plain_intersection():
    prior = ConvexPolygon.box(0, 0, 4, 4)
    cs = [ConvexPolygon.box(1, 1, 3, 3), ConvexPolygon.box(2, 0, 5, 5)]
    plain = prior.intersection(cs[0]).intersection(cs[1])
    assert math.isclose(qrelaxed_intersection(prior, cs, 0).area, plain.area)
    assert qrelaxed_intersection(prior, cs, 2).area == prior.area


def lidar(x, y, heading):
    return SensorState(ConvexPolygon.box(x - 0.01, y - 0.01, x + 0.01, y + 0.01), Arc.around(heading, 0.005))


def detection_of(sensor_xy, heading, point, model):
    dx, dy = point[0] - sensor_xy[0], point[1] - sensor_xy[1]
    return Detection(math.atan2(dy, dx) - heading, math.hypot(dx, dy))


def test_one_lidar_fooled_by_clutter_cannot_empty_the_set():
    model = SensorModel(math.radians(2.0), 0.05)
    marker, leg = (0.5, 0.2), (1.8, -1.0)
    poses = [(-2.0, 0.0, 0.0), (2.0, 2.0, -2.0), (2.5, -2.0, 2.3)]
    prior = ConvexPolygon.box(-1, -1, 2, 1.5)
    constraints = []
    for k, (x, y, h) in enumerate(poses):
        seen = leg if k == 2 else marker  # lidar 2 sees a chair leg while the bar is occluded
        constraints.append(sensor_constraint(lidar(x, y, h), model, [detection_of((x, y), h, seen, model)]))
    plain = qrelaxed_intersection(prior, constraints, 0)
    robust = qrelaxed_intersection(prior, constraints, 1)
    assert not exactly_inside(plain, *marker)
    assert exactly_inside(robust, *marker)
    assert robust.area < 0.5 * prior.area


def test_sensor_constraint_holds_the_marker_for_noise_at_the_bounds():
    model = SensorModel(math.radians(3.0), 0.05)
    rng = np.random.default_rng(1)
    for _ in range(200):
        x, y, h = rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-math.pi, math.pi)
        marker = (rng.uniform(-3, 3), rng.uniform(-3, 3))
        det = detection_of((x, y), h, marker, model)
        det = Detection(det.bearing_rad + model.bearing_bound_rad * rng.choice([-1, 1]),
                        max(0.0, det.range_m + model.range_bound_m * rng.choice([-1, 1])))  # fmt: skip
        if det.range_m <= model.range_bound_m:
            continue
        c = sensor_constraint(lidar(x, y, h), model, [det])
        assert exactly_inside(c, *marker)

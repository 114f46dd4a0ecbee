"""The sensor-position update's shortcut (``_inside_a_translate``): when it says the position
set lies in P (+) sector, it does, exactly (rational arithmetic on the float vertices)."""

import math
from fractions import Fraction

import numpy as np

from hilloc.estimators.set_theoretic import _inside_a_translate
from hilloc.geometry import Arc, ConvexPolygon

from exact_oracle import hull, rational, sum_vertices


def inside_exact(ccw: list, point) -> bool:
    x = (Fraction(point[0]), Fraction(point[1]))
    n = len(ccw)
    return all(
        (ccw[(k + 1) % n][0] - ccw[k][0]) * (x[1] - ccw[k][1]) - (ccw[(k + 1) % n][1] - ccw[k][1]) * (x[0] - ccw[k][0])
        >= 0
        for k in range(n)
    )


def instance(rng):
    """A marker set near the origin, a small sensor set at 0.4-6 m, and the sector from the
    first towards the second: bearings and ranges around the true ones, from very tight to loose."""
    cx, cy = rng.uniform(-2, 2, 2)
    angles = np.sort(rng.uniform(0, 2 * math.pi, int(rng.integers(3, 9))))
    radius = rng.uniform(0.005, 0.15)
    base = ConvexPolygon.hull([(cx + radius * math.cos(a), cy + radius * math.sin(a)) for a in angles])
    direction, distance = rng.uniform(-math.pi, math.pi), rng.uniform(0.4, 6.0)
    sx, sy = cx + distance * math.cos(direction), cy + distance * math.sin(direction)
    u = rng.uniform(0.002, 0.03)
    inner = ConvexPolygon.box(sx - u, sy - u, sx + u, sy + u)
    half = rng.uniform(0.001, 0.3)
    bearings = Arc.around(direction + rng.uniform(-1, 1) * half, half)
    e_r = rng.uniform(0.002, 0.15)
    measured = distance + rng.uniform(-1, 1) * e_r
    return base, inner, bearings, measured - e_r, measured + e_r


def test_when_it_says_inside_the_sensor_set_is_inside_the_exact_sum():
    rng = np.random.default_rng(11)
    said = {True: 0, False: 0}
    for _ in range(600):
        base, inner, bearings, r_min, r_max = instance(rng)
        inside = _inside_a_translate(inner, base, bearings, r_min, r_max)
        said[inside] += 1
        if not inside:
            continue
        # The localizer's sector polygon (outer), summed with the marker set exactly.
        sector = ConvexPolygon.annular_sector((0.0, 0.0), r_min, r_max, bearings, math.radians(3.0))
        exact_sum = hull(sum_vertices(base, sector))
        assert all(inside_exact(exact_sum, p) for p in inner.points)
        # And the geometry's own intersection keeps the whole sensor set.
        kept = inner & (base + sector)
        kept_pts = [rational(p) for p in kept.points]
        assert all(inside_exact(kept_pts, p) for p in inner.points)
    assert said[True] > 100 and said[False] > 100  # both answers are exercised


def test_a_sensor_set_reaching_out_of_the_range_band_is_not_inside():
    base = ConvexPolygon.box(-0.01, -0.01, 0.01, 0.01)
    bearings = Arc.around(0.0, math.radians(10))
    # The sensor set pokes 1 mm beyond r_max = 1.0 (+ the marker set's 1 cm): never inside.
    inner = ConvexPolygon.box(0.995, -0.005, 1.011, 0.005)
    assert not _inside_a_translate(inner, base, bearings, 0.9, 1.0)
    assert _inside_a_translate(ConvexPolygon.box(0.95, -0.005, 0.96, 0.005), base, bearings, 0.9, 1.0)

"""The exact oracle of the soundness tests: rational arithmetic on the float vertices.

Containment is never decided with a float tolerance. A computed polygon's vertices are
floats, hence rationals; a point is inside when every edge's orientation determinant,
evaluated in ``fractions.Fraction``, is >= 0. Exact reference sets (intersections, sums,
hulls) are computed in rationals too, and a convex set is inside a convex polygon exactly
when its vertices are. Curved sets (sectors) are sampled at 60 significant digits with
mpmath, and a sample counts only when mpmath puts its float rounding inside the exact set.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from fractions import Fraction

import mpmath
from hypothesis import settings

from hilloc.geometry import Arc, ConvexPolygon

RPoint = tuple[Fraction, Fraction]


def examples(n: int) -> int:
    """A property's example count: ``n`` in CI, the profile's (5000) when it asks for more."""
    return max(n, settings().max_examples)


def rational(p: Sequence[float]) -> RPoint:
    return (Fraction(p[0]), Fraction(p[1]))


def orient(a: RPoint, b: RPoint, c: RPoint) -> Fraction:
    return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])


def is_strictly_convex_ccw(poly: ConvexPolygon) -> bool:
    """Every vertex a strict left turn, vertices distinct, winding once (exactly)."""
    pts = [rational(p) for p in poly.points]
    n = len(pts)
    if n <= 2:
        return len(set(pts)) == n
    if any(orient(pts[k - 1], pts[k], pts[(k + 1) % n]) <= 0 for k in range(n)):
        return False
    # All left turns and the edge directions wind once: the signed area is positive and no
    # edge direction goes backwards through the start (one pass of the angle's half-planes).
    halves = [_half(pts[k], pts[(k + 1) % n]) for k in range(n)]
    changes = sum(halves[k] != halves[k - 1] for k in range(n))
    return changes <= 2


def _half(a: RPoint, b: RPoint) -> int:
    dy = b[1] - a[1]
    return 0 if dy > 0 or (dy == 0 and b[0] > a[0]) else 1


def contains(poly: ConvexPolygon, point: Sequence) -> bool:
    """Whether the (rational or float) point is in the polygon, exactly."""
    x = (Fraction(point[0]), Fraction(point[1]))
    pts = [rational(p) for p in poly.points]
    n = len(pts)
    if n == 0:
        return False
    if n == 1:
        return pts[0] == x
    if n == 2:
        a, b = pts
        return (orient(a, b, x) == 0 and min(a[0], b[0]) <= x[0] <= max(a[0], b[0])
                and min(a[1], b[1]) <= x[1] <= max(a[1], b[1]))  # fmt: skip
    return all(orient(pts[k], pts[(k + 1) % n], x) >= 0 for k in range(n))


def contains_all(poly: ConvexPolygon, points: Iterable[Sequence]) -> bool:
    return all(contains(poly, p) for p in points)


def hull(points: Iterable[RPoint]) -> list[RPoint]:
    """The exact convex hull (CCW, collinear points dropped)."""
    pts = sorted(set(points))
    if len(pts) <= 2:
        return pts

    def chain(seq):
        out: list[RPoint] = []
        for p in seq:
            while len(out) >= 2 and orient(out[-2], out[-1], p) <= 0:
                out.pop()
            out.append(p)
        return out

    return chain(pts)[:-1] + chain(list(reversed(pts)))[:-1]


def intersection_vertices(p: ConvexPolygon, q: ConvexPolygon) -> list[RPoint]:
    """The vertices of the exact intersection of two polygons (>= 3 vertices each)."""
    out = [rational(v) for v in p.points]
    qs = [rational(v) for v in q.points]
    for k in range(len(qs)):
        a, b = qs[k], qs[(k + 1) % len(qs)]
        clipped = []
        for i in range(len(out)):
            u, w = out[i], out[(i + 1) % len(out)]
            du, dw = orient(a, b, u), orient(a, b, w)
            if du >= 0:
                clipped.append(u)
            if (du >= 0) != (dw >= 0):
                t = du / (du - dw)
                clipped.append((u[0] + t * (w[0] - u[0]), u[1] + t * (w[1] - u[1])))
        out = clipped
        if not out:
            return []
    return out


def sum_vertices(p: ConvexPolygon, q: ConvexPolygon) -> list[RPoint]:
    """The exact vertex sums p_i + q_j (their hull is P (+) Q)."""
    return [(a[0] + b[0], a[1] + b[1]) for a in map(rational, p.points) for b in map(rational, q.points)]


def sector_samples(centre, r_min: float, r_max: float, arc: Arc, n: int = 64) -> list[tuple[float, float]]:
    """Float points of the exact (annular) sector, its boundary included: corners, both arcs,
    both radial edges. Each is computed at 60 digits and rounded; it is kept only if mpmath
    (at 60 digits, far below a float's resolution) puts the rounded point in the exact set."""
    mp = mpmath.mp.clone()
    mp.dps = 60
    cx, cy = mp.mpf(centre[0]), mp.mpf(centre[1])
    lo = max(mp.mpf(r_min), mp.mpf(0))
    hi = mp.mpf(r_max)
    t0, w = mp.mpf(arc.start), mp.mpf(arc.width)
    params = []
    for k in range(n + 1):
        s = mp.mpf(k) / n
        params += [(hi, t0 + s * w), (lo, t0 + s * w), (lo + s * (hi - lo), t0), (lo + s * (hi - lo), t0 + w)]
    out = []
    for r, t in params:
        x = float(cx + r * mp.cos(t))
        y = float(cy + r * mp.sin(t))
        if _in_exact_sector(mp, (x, y), cx, cy, lo, hi, t0, w):
            out.append((x, y))
    return out


def _in_exact_sector(mp, point, cx, cy, lo, hi, t0, w) -> bool:
    dx, dy = mp.mpf(point[0]) - cx, mp.mpf(point[1]) - cy
    r = mp.sqrt(dx * dx + dy * dy)
    if not lo <= r <= hi:
        return False
    if r == 0:
        return True
    offset = mp.fmod(mp.atan2(dy, dx) - t0, 2 * mp.pi)
    if offset < 0:
        offset += 2 * mp.pi
    return offset <= w or w >= 2 * mp.pi


def direction_in_arc(dx, dy, arc: Arc) -> bool:
    """Whether the direction of the exact (rational) vector (dx, dy) lies in the arc,
    decided at 60 digits (the arc's float end points are exact)."""
    mp = mpmath.mp.clone()
    mp.dps = 60
    if arc.is_full:
        return True
    x, y = Fraction(dx), Fraction(dy)
    angle = mp.atan2(mp.mpf(y.numerator) / y.denominator, mp.mpf(x.numerator) / x.denominator)
    offset = mp.fmod(angle - mp.mpf(arc.start), 2 * mp.pi)
    if offset < 0:
        offset += 2 * mp.pi
    return offset <= mp.mpf(arc.width)


def angle_in_arc(angle: float, arc: Arc) -> bool:
    """Whether the (float) angle lies in the arc modulo 2 pi, decided at 60 digits."""
    if arc.is_full:
        return True
    mp = mpmath.mp.clone()
    mp.dps = 60
    offset = mp.fmod(mp.mpf(angle) - mp.mpf(arc.start), 2 * mp.pi)
    if offset < 0:
        offset += 2 * mp.pi
    return offset <= mp.mpf(arc.width)

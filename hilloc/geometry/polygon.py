"""Convex polygons as small immutable values, every operation an outer approximation.

A ``ConvexPolygon`` holds its vertices counter-clockwise (0 vertices: empty;
1: a point; 2: a segment). The sets of the localizer have 4 to 30 vertices,
where per-call overhead dominates: the operations here run on plain Python
floats, which on this machine outrun both numpy on the same arrays and
shapely/GEOS (see ``benchmarks/bench_geometry.py`` for the figures); numpy is
used for vectorised point tests over grids.

Soundness in floating point: the constructors of curved sets (disks,
sectors, annular sectors) and of boxes widen their result by ``GUARD``
(1 nm, 1 nrad), three or more orders of magnitude above the rounding of the
operations applied to them afterwards (~1e-15 m per operation at lab scale,
and the relative tolerances below, 1e-12 of the coordinates' scale). The
inclusion tests of ``intersection`` accept points within that tolerance,
which can only add area. So a point inside the exact set stays inside the
computed one.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

import numpy as np

from hilloc.geometry.arc import FULL_CIRCLE, TWO_PI, Arc

#: Outward widening (metres and radians) applied by constructors of curved and box sets.
GUARD = 1e-9
#: Relative tolerance of inclusion and intersection tests (times the coordinates' scale).
_REL_TOL = 1e-12

Point = tuple[float, float]


class ConvexPolygon:
    """A convex polygon (or point, segment, empty set) in the plane."""

    __slots__ = ("_pts", "_area", "_array", "_bounds", "_edges")

    def __init__(self, vertices: Iterable[Sequence[float]] | np.ndarray) -> None:
        """Wrap vertices that are already convex and counter-clockwise (use ``hull`` otherwise)."""
        if isinstance(vertices, np.ndarray):
            vertices = vertices.reshape(-1, 2).tolist()
        self._pts: tuple[Point, ...] = tuple((float(x), float(y)) for x, y in vertices)
        self._area: float | None = None
        self._array: np.ndarray | None = None
        self._bounds: tuple[float, float, float, float] | None = None
        self._edges: tuple[Point, list[tuple[float, float, float]]] | None = None

    @classmethod
    def _wrap(cls, pts: list[Point] | tuple[Point, ...]) -> ConvexPolygon:
        out = cls.__new__(cls)
        out._pts = tuple(pts)
        out._area = None
        out._array = None
        out._bounds = None
        out._edges = None
        return out

    # ----- constructors -----------------------------------------------------------------
    @classmethod
    def empty(cls) -> ConvexPolygon:
        return cls._wrap(())

    @classmethod
    def box(cls, xmin: float, ymin: float, xmax: float, ymax: float) -> ConvexPolygon:
        """The axis-aligned box, widened by ``GUARD``."""
        if not (xmin <= xmax and ymin <= ymax):
            raise ValueError(f"box needs xmin <= xmax and ymin <= ymax, got {xmin, ymin, xmax, ymax}")
        g = GUARD
        x0, y0, x1, y1 = float(xmin) - g, float(ymin) - g, float(xmax) + g, float(ymax) + g
        return cls._wrap(((x0, y0), (x1, y0), (x1, y1), (x0, y1)))

    @classmethod
    def hull(cls, points: Iterable[Sequence[float]] | np.ndarray) -> ConvexPolygon:
        """The convex hull of a point cloud (Andrew's monotone chain)."""
        if isinstance(points, np.ndarray):
            points = points.reshape(-1, 2).tolist()
        return cls._wrap(_convex_hull([(float(x), float(y)) for x, y in points]))

    @classmethod
    def disk(cls, centre: Sequence[float], radius: float, n_vertices: int = 16) -> ConvexPolygon:
        """A regular polygon circumscribing the disk B2(centre, radius)."""
        if radius < 0:
            raise ValueError(f"disk needs radius >= 0, got {radius}")
        if n_vertices < 3:
            raise ValueError(f"disk needs at least 3 vertices, got {n_vertices}")
        r = (radius + GUARD) / math.cos(math.pi / n_vertices) * (1 + 4e-16)
        cx, cy = float(centre[0]), float(centre[1])
        step = TWO_PI / n_vertices
        return cls._wrap([(cx + r * math.cos(k * step), cy + r * math.sin(k * step)) for k in range(n_vertices)])

    @classmethod
    def annular_sector(
        cls,
        centre: Sequence[float],
        r_min: float,
        r_max: float,
        angles: Arc,
        max_step_rad: float = math.radians(3.0),
    ) -> ConvexPolygon:
        """A convex polygon containing {centre + r (cos t, sin t) : r_min <= r <= r_max, t in angles}.

        With ``r_min <= 0`` this is a circular sector (Li et al. 2023, Fig. 5 left), otherwise
        an annular sector (Fig. 5 right). The outer arc is cut into pieces of at most
        ``max_step_rad``; each piece lies in the triangle of its two end points and the
        meeting point of their tangents, so those points circumscribe the arc. The inner arc
        is replaced by its chord, which lies inside it, as the convex hull requires.
        """
        if r_max < 0 or r_max < r_min:
            raise ValueError(f"annular_sector needs 0 <= r_max and r_min <= r_max, got {r_min}, {r_max}")
        arc = angles.widen(GUARD)
        if arc.is_full:
            return cls.disk(centre, r_max, max(8, math.ceil(TWO_PI / max_step_rad)))
        cx, cy = float(centre[0]), float(centre[1])
        r_out = (r_max + GUARD) * (1 + 4e-16)
        r_in = r_min - GUARD
        # A piece must stay well under pi for its tangents to meet on the outside.
        pieces = max(1, math.ceil(arc.width / max_step_rad), math.ceil(arc.width / (math.pi / 2)))
        step = arc.width / pieces
        r_tan = r_out / math.cos(0.5 * step) * (1 + 4e-16)
        t0 = arc.start
        pts: list[Point] = [(cx + r_out * math.cos(t0), cy + r_out * math.sin(t0))]
        for k in range(pieces):
            t = t0 + (k + 0.5) * step
            pts.append((cx + r_tan * math.cos(t), cy + r_tan * math.sin(t)))
        t1 = t0 + arc.width
        pts.append((cx + r_out * math.cos(t1), cy + r_out * math.sin(t1)))
        if arc.width <= math.pi:
            if r_in <= 0:
                pts.append((cx, cy))
            else:
                pts.append((cx + r_in * math.cos(t1), cy + r_in * math.sin(t1)))
                pts.append((cx + r_in * math.cos(t0), cy + r_in * math.sin(t0)))
            return cls._wrap(_drop_collinear(pts, _REL_TOL * (1.0 + abs(cx) + abs(cy) + r_tan)))
        # Wider than a half-turn: the inner arc bulges into the hull; circumscribe it too.
        if r_in <= 0:
            pts.append((cx, cy))
        else:
            r_in_tan = r_in / math.cos(0.5 * step)
            for k in range(pieces + 1):
                t = t0 + k * step
                pts.append((cx + r_in * math.cos(t), cy + r_in * math.sin(t)))
            for k in range(pieces):
                t = t0 + (k + 0.5) * step
                pts.append((cx + r_in_tan * math.cos(t), cy + r_in_tan * math.sin(t)))
        return cls._wrap(_convex_hull(pts))

    # ----- properties ------------------------------------------------------------------------
    @property
    def vertices(self) -> np.ndarray:
        """The vertices, counter-clockwise, as a read-only (N, 2) array."""
        if self._array is None:
            a = np.array(self._pts, dtype=float).reshape(-1, 2)
            a.setflags(write=False)
            self._array = a
        return self._array

    @property
    def points(self) -> tuple[Point, ...]:
        """The vertices as a tuple of (x, y) tuples."""
        return self._pts

    def __len__(self) -> int:
        return len(self._pts)

    @property
    def is_empty(self) -> bool:
        return not self._pts

    @property
    def area(self) -> float:
        if self._area is None:
            self._area = _signed_area(self._pts) if len(self._pts) >= 3 else 0.0
        return self._area

    @property
    def centroid(self) -> Point:
        """The mean of the vertices (inside the polygon; not the area centroid)."""
        if not self._pts:
            raise ValueError("an empty polygon has no centroid")
        n = len(self._pts)
        return (sum(p[0] for p in self._pts) / n, sum(p[1] for p in self._pts) / n)

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax)."""
        if self._bounds is None:
            if not self._pts:
                raise ValueError("an empty polygon has no bounds")
            xs = [p[0] for p in self._pts]
            ys = [p[1] for p in self._pts]
            self._bounds = (min(xs), min(ys), max(xs), max(ys))
        return self._bounds

    def _scale(self) -> float:
        """An upper bound of 1 + |x| + |y| over the vertices: what rounding errors scale with."""
        if not self._pts:
            return 1.0
        xmin, ymin, xmax, ymax = self.bounds
        return 1.0 + max(-xmin, xmax) + max(-ymin, ymax)

    def _bottom_edges(self) -> tuple[Point, list[tuple[float, float, float]]]:
        if self._edges is None:
            self._edges = _edges_from_bottom(self._pts)
        return self._edges

    # ----- predicates ------------------------------------------------------------------------
    def contains(self, point: Sequence[float], tol: float = 0.0) -> bool:
        """Whether ``point`` lies in the polygon (or within ``tol`` metres of it)."""
        return _contains(self._pts, float(point[0]), float(point[1]), tol)

    def contains_disk(self, centre: Sequence[float], radius: float) -> bool:
        """Whether the whole disk B2(centre, radius) lies in the polygon (exact test)."""
        pts = self._pts
        n = len(pts)
        if n < 3:
            return False
        x, y = float(centre[0]), float(centre[1])
        for k in range(n):
            ax, ay = pts[k]
            bx, by = pts[(k + 1) % n]
            ex, ey = bx - ax, by - ay
            if ex * (y - ay) - ey * (x - ax) < radius * math.hypot(ex, ey):
                return False
        return True

    def contains_points(self, points: np.ndarray, tol: float = 0.0) -> np.ndarray:
        """Vectorised ``contains`` over an (K, 2) array of points."""
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        v = self.vertices
        n = v.shape[0]
        if n == 0:
            return np.zeros(len(pts), dtype=bool)
        if n <= 2:
            return np.array([_contains(self._pts, x, y, tol) for x, y in pts.tolist()], dtype=bool)
        edges = np.roll(v, -1, axis=0) - v
        lengths = np.hypot(edges[:, 0], edges[:, 1])
        rel = pts[:, None, :] - v[None, :, :]
        cross = edges[None, :, 0] * rel[:, :, 1] - edges[None, :, 1] * rel[:, :, 0]
        return np.all(cross >= -tol * lengths[None, :], axis=1)

    # ----- set operations --------------------------------------------------------------------
    def intersection(self, other: ConvexPolygon) -> ConvexPolygon:
        """P & Q by clipping P with each edge line of Q (Sutherland-Hodgman).

        A vertex within the tolerance of a clipping line is kept, which can only add area.
        """
        p, q = self._pts, other._pts
        if not p or not q:
            return ConvexPolygon.empty()
        tol = _REL_TOL * max(self._scale(), other._scale())
        if len(q) <= 2 or len(p) <= 2:
            return _intersect_degenerate(p, q, tol)
        pxmin, pymin, pxmax, pymax = self.bounds
        qxmin, qymin, qxmax, qymax = other.bounds
        if pxmin > qxmax + tol or qxmin > pxmax + tol or pymin > qymax + tol or qymin > pymax + tol:
            return ConvexPolygon.empty()
        # The subject's bounding box: an edge line that leaves the whole box inside cannot cut.
        bx0, by0, bx1, by1 = pxmin, pymin, pxmax, pymax
        if len(q) > len(p):
            # Clip by the polygon with fewer edges: fewer passes.
            p, q = q, p
            bx0, by0, bx1, by1 = qxmin, qymin, qxmax, qymax
        out = list(p)
        nq = len(q)
        for k in range(nq):
            ax, ay = q[k]
            bx, by = q[(k + 1) % nq]
            ex, ey = bx - ax, by - ay
            length = math.hypot(ex, ey)
            if length == 0.0:
                continue
            nx, ny = -ey / length, ex / length  # inward unit normal of a CCW edge
            # The box corner deepest on the outer side of the line.
            cx = bx0 if nx > 0 else bx1
            cy = by0 if ny > 0 else by1
            if (cx - ax) * nx + (cy - ay) * ny >= -tol:
                continue
            dist = [(x - ax) * nx + (y - ay) * ny for x, y in out]
            if min(dist) >= -tol:
                continue
            if max(dist) < -tol:
                return ConvexPolygon.empty()
            clipped: list[Point] = []
            m = len(out)
            for i in range(m):
                d0, d1 = dist[i], dist[(i + 1) % m]
                if d0 >= -tol:
                    clipped.append(out[i])
                if (d0 >= -tol) != (d1 >= -tol):
                    # Crossing of the line at distance -tol (the tolerant boundary).
                    t = (d0 + tol) / (d0 - d1)
                    x0, y0 = out[i]
                    x1, y1 = out[(i + 1) % m]
                    clipped.append((x0 + t * (x1 - x0), y0 + t * (y1 - y0)))
            out = clipped
            if not out:
                return ConvexPolygon.empty()
        return ConvexPolygon._wrap(_drop_collinear(_dedupe(out, tol), tol))

    __and__ = intersection

    def minkowski(self, other: ConvexPolygon) -> ConvexPolygon:
        """P (+) Q = {p + q}: the edges of both merged by direction (O(n + m))."""
        p, q = self._pts, other._pts
        if not p or not q:
            return ConvexPolygon.empty()
        p0, pe = self._bottom_edges()
        q0, qe = other._bottom_edges()
        x, y = p0[0] + q0[0], p0[1] + q0[1]
        if not pe and not qe:
            return ConvexPolygon._wrap([(x, y)])
        tol = _REL_TOL * (self._scale() + other._scale())
        # From the bottom vertex the edge directions of a CCW polygon increase through [0, 2pi);
        # sorting both lists of edges by direction walks the boundary of the sum.
        edges = sorted(pe + qe)
        out: list[Point] = [(x, y)]
        lx = ly = 0.0
        for _, ex, ey in edges:
            x, y = x + ex, y + ey
            # An edge parallel to the previous one extends it (the vertex between would be
            # within rounding of the line).
            if abs(lx * ey - ly * ex) <= tol * (abs(ex) + abs(ey)) and lx * ex + ly * ey > 0:
                out[-1] = (x, y)
                lx, ly = lx + ex, ly + ey
            else:
                out.append((x, y))
                lx, ly = ex, ey
        out.pop()  # the walk returns to its start
        if len(out) >= 3:
            # The first and last edges may be parallel too.
            (ax, ay), (bx, by), (cx, cy) = out[-1], out[0], out[1]
            if abs((bx - ax) * (cy - by) - (by - ay) * (cx - bx)) <= tol * (abs(cx - ax) + abs(cy - ay)):
                out.pop(0)
        return ConvexPolygon._wrap(out)

    __add__ = minkowski

    def translate(self, offset: Sequence[float]) -> ConvexPolygon:
        dx, dy = float(offset[0]), float(offset[1])
        return ConvexPolygon._wrap([(x + dx, y + dy) for x, y in self._pts])

    def __neg__(self) -> ConvexPolygon:
        """Point reflection through the origin, {-p}."""
        return ConvexPolygon._wrap([(-x, -y) for x, y in self._pts])

    def simplify_outer(self, max_vertices: int) -> ConvexPolygon:
        """A polygon with at most ``max_vertices`` vertices that contains this one.

        Repeatedly removes the edge whose removal (extending its two neighbours to their
        meeting point) adds the least area. Needs ``max_vertices >= 4``.
        """
        if max_vertices < 4:
            raise ValueError(f"simplify_outer needs max_vertices >= 4, got {max_vertices}")
        v = list(self._pts)
        while len(v) > max_vertices:
            best = None
            n = len(v)
            for i in range(n):
                a, b, c, d = v[i - 1], v[i], v[(i + 1) % n], v[(i + 2) % n]
                meet = _line_meet(a, b, c, d)
                if meet is None:
                    continue
                added = abs(_cross3(b, meet, c)) * 0.5
                if best is None or added < best[0]:
                    best = (added, i, meet)
            if best is None:
                break
            _, i, meet = best
            v[i] = meet
            del v[(i + 1) % len(v)]
        return ConvexPolygon._wrap(v)

    def __repr__(self) -> str:
        return f"ConvexPolygon({list(self._pts)!r})"


def hull_of(polygons: Iterable[ConvexPolygon]) -> ConvexPolygon:
    """The convex hull of several polygons (empty ones ignored)."""
    parts = [p for p in polygons if not p.is_empty]
    if not parts:
        return ConvexPolygon.empty()
    if len(parts) == 1:
        return parts[0]
    return ConvexPolygon._wrap(_convex_hull([pt for p in parts for pt in p.points]))


def bearing_range(origin_set: ConvexPolygon, target_set: ConvexPolygon) -> Arc:
    """Directions of t - o for o in ``origin_set``, t in ``target_set`` (beta_min, beta_max of
    Li et al. 2023 eq. 9). The whole circle when the sets touch or overlap.

    The difference set is the hull of the vertex differences, so its extreme directions are
    among theirs; if those all fit in a wedge narrower than pi the set misses the origin.
    """
    o_pts, t_pts = origin_set.points, target_set.points
    if not o_pts or not t_pts:
        raise ValueError("bearing_range of an empty set")
    tol = _REL_TOL * (origin_set._scale() + target_set._scale())
    ox, oy = origin_set.centroid
    tx, ty = target_set.centroid
    if len(o_pts) * len(t_pts) > 64:
        # Many pairs: the n + m vertices of the difference set are cheaper than n * m pairs.
        t_pts = target_set.minkowski(-origin_set).points
        o_pts = ((0.0, 0.0),)
    rx, ry = tx - ox, ty - oy  # a direction inside the difference set
    ref = math.atan2(ry, rx)
    lo = hi = 0.0
    d2min = math.inf
    atan2 = math.atan2
    for px, py in t_pts:
        for qx, qy in o_pts:
            dx, dy = px - qx, py - qy
            # Angle of d relative to r, in (-pi, pi].
            rel = atan2(rx * dy - ry * dx, rx * dx + ry * dy)
            if rel < lo:
                lo = rel
            elif rel > hi:
                hi = rel
            d2 = dx * dx + dy * dy
            if d2 < d2min:
                d2min = d2
    dmin = math.sqrt(d2min)
    if dmin <= 16 * tol or hi - lo >= math.pi - 1e-9:
        return FULL_CIRCLE
    # The direction of a difference of length d is known to ~tol/d: widen by that, and by ulps.
    margin = 8 * tol / dmin + 1e-15
    return Arc.from_bounds(ref + lo - margin, ref + hi + margin)


# ----- helpers --------------------------------------------------------------------------------
def _convex_hull(points: list[Point]) -> tuple[Point, ...]:
    pts = sorted(set(points))
    if len(pts) <= 2:
        return tuple(pts)

    def chain(seq):
        out: list[Point] = []
        for p in seq:
            while len(out) >= 2 and _cross3(out[-2], out[-1], p) <= 0:
                out.pop()
            out.append(p)
        return out

    lower = chain(pts)
    upper = chain(reversed(pts))
    return tuple(lower[:-1] + upper[:-1])


def _cross3(o: Point, a: Point, b: Point) -> float:
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


def _contains(pts: Sequence[Point], x: float, y: float, tol: float) -> bool:
    n = len(pts)
    if n == 0:
        return False
    if n == 1:
        return math.hypot(x - pts[0][0], y - pts[0][1]) <= tol
    if n == 2:
        return _segment_distance(pts[0], pts[1], x, y) <= tol
    for k in range(n):
        ax, ay = pts[k]
        bx, by = pts[(k + 1) % n]
        ex, ey = bx - ax, by - ay
        if ex * (y - ay) - ey * (x - ax) < -tol * math.hypot(ex, ey):
            return False
    return True


def _segment_distance(a: Point, b: Point, x: float, y: float) -> float:
    ex, ey = b[0] - a[0], b[1] - a[1]
    denom = ex * ex + ey * ey
    t = 0.0 if denom == 0 else min(1.0, max(0.0, ((x - a[0]) * ex + (y - a[1]) * ey) / denom))
    return math.hypot(x - a[0] - t * ex, y - a[1] - t * ey)


def _intersect_degenerate(p: Sequence[Point], q: Sequence[Point], tol: float) -> ConvexPolygon:
    """Intersection when one side is a point or a segment (sampled along the segment's line)."""
    if len(p) > len(q):
        p, q = q, p
    if len(p) == 1:
        return ConvexPolygon._wrap(p) if _contains(q, p[0][0], p[0][1], tol) else ConvexPolygon.empty()
    # p is a segment: clip its parameter range against q.
    (ax, ay), (bx, by) = p
    t_lo, t_hi = 0.0, 1.0
    if len(q) == 1:
        return ConvexPolygon._wrap(q) if _segment_distance(p[0], p[1], *q[0]) <= tol else ConvexPolygon.empty()
    edges = [(q[k], q[(k + 1) % len(q)]) for k in range(len(q))] if len(q) >= 3 else None
    if edges is None:
        # Two segments: they meet in at most a point unless collinear; keep it simple and outer.
        hit = _segment_crossing(p, q, tol)
        return ConvexPolygon._wrap([hit]) if hit is not None else ConvexPolygon.empty()
    for (cx, cy), (dx, dy) in edges:
        ex, ey = dx - cx, dy - cy
        length = math.hypot(ex, ey)
        if length == 0:
            continue
        d0 = (ex * (ay - cy) - ey * (ax - cx)) / length + tol
        d1 = (ex * (by - cy) - ey * (bx - cx)) / length + tol
        if d0 < 0 and d1 < 0:
            return ConvexPolygon.empty()
        if d0 < 0 or d1 < 0:
            t = d0 / (d0 - d1)
            if d0 < 0:
                t_lo = max(t_lo, t)
            else:
                t_hi = min(t_hi, t)
    if t_lo > t_hi:
        return ConvexPolygon.empty()
    a = (ax + t_lo * (bx - ax), ay + t_lo * (by - ay))
    b = (ax + t_hi * (bx - ax), ay + t_hi * (by - ay))
    return ConvexPolygon._wrap([a] if a == b else [a, b])


def _segment_crossing(p: Sequence[Point], q: Sequence[Point], tol: float) -> Point | None:
    (ax, ay), (bx, by) = p
    (cx, cy), (dx, dy) = q
    rx, ry, sx, sy = bx - ax, by - ay, dx - cx, dy - cy
    denom = rx * sy - ry * sx
    if denom == 0:
        for x, y in (q[0], q[1]):
            if _segment_distance(p[0], p[1], x, y) <= tol:
                return (x, y)
        return None
    t = ((cx - ax) * sy - (cy - ay) * sx) / denom
    u = ((cx - ax) * ry - (cy - ay) * rx) / denom
    lr, ls = math.hypot(rx, ry), math.hypot(sx, sy)
    if -tol / lr <= t <= 1 + tol / lr and -tol / ls <= u <= 1 + tol / ls:
        return (ax + t * rx, ay + t * ry)
    return None


def _line_meet(a: Point, b: Point, c: Point, d: Point) -> Point | None:
    """Meeting point of line a->b extended forward and line c->d extended backward, if the
    turn from a->b to c->d is less than pi (else None)."""
    rx, ry = b[0] - a[0], b[1] - a[1]
    sx, sy = d[0] - c[0], d[1] - c[1]
    denom = rx * sy - ry * sx
    if denom <= 0:
        return None
    t = ((c[0] - a[0]) * sy - (c[1] - a[1]) * sx) / denom
    if t < 1.0:
        return None
    return (a[0] + t * rx, a[1] + t * ry)


def _dedupe(pts: list[Point], tol: float) -> list[Point]:
    """Drop consecutive (and wrap-around) points closer than ``tol``."""
    out: list[Point] = []
    for p in pts:
        if not out or abs(p[0] - out[-1][0]) + abs(p[1] - out[-1][1]) > tol:
            out.append(p)
    while len(out) > 1 and abs(out[0][0] - out[-1][0]) + abs(out[0][1] - out[-1][1]) <= tol:
        out.pop()
    return out


def _drop_collinear(pts: list[Point], tol: float) -> tuple[Point, ...]:
    """Remove reflex vertices and vertices within ``tol`` of the chord of their neighbours.

    Each removal moves the boundary inward by at most ``tol`` (far below ``GUARD``); a
    vertex is tested against the last vertex kept, so a run of removals cannot add up.
    """
    v = list(pts)
    changed = True
    while changed and len(v) > 2:
        changed = False
        kept: list[Point] = []
        n = len(v)
        for i in range(n):
            px, py = kept[-1] if kept else v[-1]
            cx, cy = v[i]
            nx, ny = v[(i + 1) % n]
            cross = (cx - px) * (ny - cy) - (cy - py) * (nx - cx)
            chord = math.hypot(nx - px, ny - py)
            redundant = cross <= tol * chord if chord > tol else math.hypot(cx - px, cy - py) <= tol
            if redundant:
                changed = True
            else:
                kept.append(v[i])
        v = kept
    if len(v) < 3:
        return _convex_hull(list(pts))
    return tuple(v)


def _signed_area(pts: Sequence[Point]) -> float:
    n = len(pts)
    total = 0.0
    for i in range(n):
        x0, y0 = pts[i]
        x1, y1 = pts[(i + 1) % n]
        total += x0 * y1 - x1 * y0
    return 0.5 * total


def _edges_from_bottom(pts: Sequence[Point]) -> tuple[Point, list[tuple[float, float, float]]]:
    """The bottom-most (then left-most) vertex and the non-zero edges, each as (direction in
    [0, 2pi), dx, dy). That vertex starts the edge of least direction (ties: lowest start)."""
    n = len(pts)
    edges = []
    atan2 = math.atan2
    best = None
    x1, y1 = pts[0]
    for k in range(n - 1, -1, -1):
        x0, y0 = pts[k]
        dx, dy = x1 - x0, y1 - y0
        if dx != 0.0 or dy != 0.0:
            a = atan2(dy, dx)
            if a < 0:
                a += TWO_PI
            edges.append((a, dx, dy))
            key = (a, y0, x0)
            if best is None or key < best[0]:
                best = (key, k)
        x1, y1 = x0, y0
    return (pts[best[1]] if best is not None else pts[0]), edges

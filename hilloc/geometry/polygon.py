"""Convex polygons as small immutable values, every operation an outer approximation.

A ``ConvexPolygon`` holds its vertices counter-clockwise and strictly convex (0 vertices:
empty; 1: a point; 2: a segment). The sets of the localizer have 4 to 32 vertices, where
per-call overhead dominates: the reference operations below run on plain Python floats
(faster than numpy or shapely/GEOS on such sets, ``benchmarks/bench_geometry.py``), and their
compiled twins (below) on small arrays; numpy is used for vectorised point tests over grids.

Soundness in floating point, with no tolerance that moves a boundary inward
(``docs/soundness.md`` has the proofs):

- convexity, hulls and the order of edge directions are decided by exact predicates
  (``hilloc.geometry.predicates``), so the hull of a point list is exact and every
  polygon is convex and counter-clockwise by construction;
- intersection clips with a tolerance that keeps near-boundary vertices (outward only),
  and every new crossing point is pushed outward until an exact test certifies it lies
  on or outside both lines it was cut from;
- the Minkowski sum takes each vertex sum p_i + q_j at the corners of its rounding box
  that face outward (the exact sum is in that box), then the exact hull;
- constructors of curved sets and boxes widen by ``GUARD`` plus a term proportional to
  the coordinates' magnitude, which dominates the rounding of their vertices at any scale.

The functions here are the reference. The hot operations (intersection, Minkowski sum,
bearing range, hulls, curved constructors) run as compiled twins in
``hilloc.geometry._kernels`` that return the same vertices bit for bit; a kernel that meets a
coordinate outside its exact range gives up and the reference runs instead.
``use_kernels(False)`` runs the reference only (the tests compare the two).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from fractions import Fraction

import numpy as np

from hilloc.geometry import _kernels as _k
from hilloc.geometry._kernels import CLIP_REL_TOL as _CLIP_REL_TOL
from hilloc.geometry.arc import FULL_CIRCLE, TWO_PI, Arc
from hilloc.geometry.predicates import CROSS_FILTER as _CROSS_FILTER
from hilloc.geometry.predicates import ORIENT_FILTER as _ORIENT_FILTER
from hilloc.geometry.predicates import UNDERFLOW_GUARD as _UNDERFLOW_GUARD
from hilloc.geometry.predicates import cross_sign, orient, two_sum_error_sign

#: Outward widening (metres and radians) applied by constructors of curved and box sets.
GUARD = 1e-9
#: Relative part of the constructors' widening, times the coordinates' magnitude: 64 ulps of
#: 1, against the ~4 ulps of rounding in ``centre + radius * cos(angle)``.
GUARD_REL = 64 * 2.0**-53
_EPS = 2.0**-53
#: hilloc's domain: coordinates and radii up to this many metres. Past it, products of
#: coordinate differences could overflow; constructors refuse larger values, and the operations
#: that multiply differences answer outer past it (the whole circle, an operand).
MAX_COORDINATE = 1e150

Point = tuple[float, float]


_use_kernels = True


@contextmanager
def use_kernels(enabled: bool) -> Iterator[None]:
    """Within the block, run the compiled kernels (True, the default) or the reference only."""
    global _use_kernels
    before, _use_kernels = _use_kernels, enabled
    try:
        yield
    finally:
        _use_kernels = before


def warm_up() -> None:
    """Load (or, the first time on a machine, compile) every kernel now, so that no step of a
    live run pays for it; a no-op when they are loaded."""
    a = ConvexPolygon.disk((0.0, 0.0), 1.0, 8)
    b = ConvexPolygon.annular_sector((1.5, 0.0), 0.5, 1.0, Arc.from_bounds(2.5, 3.5))
    hull_of([a & b, a + b, a & ConvexPolygon.box(0.5, -2.0, 2.0, 2.0)])
    bearing_range(a, b)
    _ = ((a + b).area, (a & b).bounds)


def guard(scale: float) -> float:
    """The outward widening that constructors apply to a set whose coordinates reach ``scale``."""
    return GUARD + GUARD_REL * scale


class ConvexPolygon:
    """A convex polygon (or point, segment, empty set) in the plane."""

    __slots__ = ("_tuple", "_xy", "_area", "_array", "_bounds", "_edges")

    def __init__(self, vertices: Iterable[Sequence[float]] | np.ndarray) -> None:
        """The convex hull of ``vertices`` (in any order; a convex CCW list comes back as given,
        less collinear vertices). Coordinates must be finite."""
        if isinstance(vertices, np.ndarray):
            vertices = vertices.reshape(-1, 2).tolist()
        pts = [(float(x), float(y)) for x, y in vertices]
        for x, y in pts:
            if not (abs(x) <= MAX_COORDINATE and abs(y) <= MAX_COORDINATE):
                raise ValueError(f"ConvexPolygon needs finite coordinates within {MAX_COORDINATE:g} m, got ({x}, {y})")
        self._tuple: tuple[Point, ...] | None = _convex_hull(pts)
        self._xy: np.ndarray | None = None
        self._area: float | None = None
        self._array: np.ndarray | None = None
        self._bounds: tuple[float, float, float, float] | None = None
        self._edges: list[tuple] | None = None

    @classmethod
    def _wrap(cls, pts: Sequence[Point]) -> ConvexPolygon:
        """Internal: vertices already strictly convex and CCW (the output of ``_convex_hull``)."""
        return cls._made(tuple(pts), None)

    @classmethod
    def _wrap_xy(cls, xy: np.ndarray) -> ConvexPolygon:
        """Internal: a kernel's (N, 2) vertex array, strictly convex and CCW (never written)."""
        return cls._made(None, xy)

    @classmethod
    def _made(cls, pts: tuple[Point, ...] | None, xy: np.ndarray | None) -> ConvexPolygon:
        out = cls.__new__(cls)
        out._tuple = pts
        out._xy = xy
        out._area = None
        out._array = None
        out._bounds = None
        out._edges = None
        return out

    @property
    def _pts(self) -> tuple[Point, ...]:
        if self._tuple is None:
            self._tuple = tuple(map(tuple, self._xy.tolist()))
        return self._tuple

    def _coords(self) -> np.ndarray:
        """The vertices as the kernels take them: a C-contiguous (N, 2) float64 array."""
        if self._xy is None:
            self._xy = np.array(self._tuple, dtype=float).reshape(-1, 2)
        return self._xy

    # ----- constructors -----------------------------------------------------------------
    @classmethod
    def empty(cls) -> ConvexPolygon:
        return cls._wrap(())

    @classmethod
    def box(cls, xmin: float, ymin: float, xmax: float, ymax: float) -> ConvexPolygon:
        """The axis-aligned box, widened by ``guard`` of its coordinates (rounded outward)."""
        if not (xmin <= xmax and ymin <= ymax):
            raise ValueError(f"box needs xmin <= xmax and ymin <= ymax, got {xmin, ymin, xmax, ymax}")
        xmin, ymin, xmax, ymax = float(xmin), float(ymin), float(xmax), float(ymax)
        _check_domain("box", max(abs(xmin), abs(xmax), abs(ymin), abs(ymax)))
        g = guard(max(abs(xmin), abs(xmax), abs(ymin), abs(ymax)))
        x0, y0 = _down(xmin - g), _down(ymin - g)
        x1, y1 = _up(xmax + g), _up(ymax + g)
        return cls._wrap(((x0, y0), (x1, y0), (x1, y1), (x0, y1)))

    @classmethod
    def hull(cls, points: Iterable[Sequence[float]] | np.ndarray) -> ConvexPolygon:
        """The convex hull of a point cloud (exact)."""
        return cls(points)

    @classmethod
    def disk(cls, centre: Sequence[float], radius: float, n_vertices: int = 16) -> ConvexPolygon:
        """A regular polygon circumscribing the disk B2(centre, radius)."""
        if not radius >= 0:
            raise ValueError(f"disk needs radius >= 0, got {radius}")
        if n_vertices < 3:
            raise ValueError(f"disk needs at least 3 vertices, got {n_vertices}")
        cx, cy = float(centre[0]), float(centre[1])
        _check_domain("disk", max(abs(cx), abs(cy), radius))
        g = guard(abs(cx) + abs(cy) + radius)
        r = (radius + g) / math.cos(math.pi / n_vertices) * (1 + 4 * _EPS)
        step = TWO_PI / n_vertices
        if _use_kernels:
            status, xy = _k.disk_points(cx, cy, r, n_vertices, step)
            if status == _k.DONE:
                return cls._wrap_xy(xy)
        return cls._wrap(_convex_or_hull([(cx + r * math.cos(k * step), cy + r * math.sin(k * step))
                                          for k in range(n_vertices)]))  # fmt: skip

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
        is replaced by its chord, which lies inside it, as the convex hull requires. Past a
        half-turn the outer arc's chord passes beyond the centre and the whole annular sector
        lies in the hull of the outer points (a point at radius r <= r_max in a direction of the
        arc projects on the gap's bisector to at most r cos(pi - w/2), the chord's distance at
        r = r_max), so no inner points are needed, and an annular sector wider than a half-turn
        gets the circular sector's polygon (its exact apex spares the wide angular widening that
        a small r_min would need).
        """
        if not (r_max >= 0 and r_max >= r_min):
            raise ValueError(f"annular_sector needs 0 <= r_max and r_min <= r_max, got {r_min}, {r_max}")
        cx, cy = float(centre[0]), float(centre[1])
        _check_domain("annular_sector", max(abs(cx), abs(cy), r_max))
        if angles.width > math.pi:
            r_min = min(r_min, 0.0)
        scale = abs(cx) + abs(cy) + r_max
        g = guard(scale)
        # A vertex at distance r from the centre is placed to ~4 ulps of the scale: its
        # direction to ~4 ulps * scale / r. The angular widening dominates that too, for the
        # nearest vertices: the inner chord's at r_min - g (the apex, when there is one, is exact).
        nearest = r_min - g if r_min - g > 0 else r_max + g
        arc = angles.widen(g + GUARD_REL * scale / nearest)
        if arc.is_full:
            return cls.disk(centre, r_max, max(8, math.ceil(TWO_PI / max_step_rad)))
        r_out = (r_max + g) * (1 + 4 * _EPS)
        r_in = r_min - g
        # A piece must stay well under pi for its tangents to meet on the outside.
        pieces = max(1, math.ceil(arc.width / max_step_rad), math.ceil(arc.width / (math.pi / 2)))
        step = arc.width / pieces
        r_tan = r_out / math.cos(0.5 * step) * (1 + 4 * _EPS)
        t0 = arc.start
        t1 = t0 + arc.width
        if _use_kernels:
            status, xy = _k.sector_points(cx, cy, r_out, r_in, t0, arc.width, pieces, step, r_tan, arc.width <= math.pi)
            if status == _k.DONE:
                return cls._wrap_xy(xy)
        pts: list[Point] = [(cx + r_out * math.cos(t0), cy + r_out * math.sin(t0))]
        for k in range(pieces):
            t = t0 + (k + 0.5) * step
            pts.append((cx + r_tan * math.cos(t), cy + r_tan * math.sin(t)))
        pts.append((cx + r_out * math.cos(t1), cy + r_out * math.sin(t1)))
        if r_in <= 0:
            pts.append((cx, cy))
        elif arc.width <= math.pi:
            pts.append((cx + r_in * math.cos(t1), cy + r_in * math.sin(t1)))
            pts.append((cx + r_in * math.cos(t0), cy + r_in * math.sin(t0)))
        return cls._wrap(_convex_or_hull(pts))

    # ----- properties ------------------------------------------------------------------------
    @property
    def vertices(self) -> np.ndarray:
        """The vertices, counter-clockwise, as a read-only (N, 2) array."""
        if self._array is None:
            # A copy: kernel results may share their array with another polygon.
            a = self._coords().copy()
            a.setflags(write=False)
            self._array = a
        return self._array

    @property
    def points(self) -> tuple[Point, ...]:
        """The vertices as a tuple of (x, y) tuples."""
        return self._pts

    def __len__(self) -> int:
        return len(self._tuple) if self._tuple is not None else self._xy.shape[0]

    @property
    def is_empty(self) -> bool:
        return len(self) == 0

    @property
    def area(self) -> float:
        if self._area is None:
            if len(self) < 3:
                self._area = 0.0
            elif self._xy is not None and _use_kernels:
                self._area = _k.signed_area(self._xy)
            else:
                self._area = _signed_area(self._pts)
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
            if self.is_empty:
                raise ValueError("an empty polygon has no bounds")
            if self._xy is not None and _use_kernels:
                self._bounds = _k.bounds(self._xy)
                return self._bounds
            xs = [p[0] for p in self._pts]
            ys = [p[1] for p in self._pts]
            self._bounds = (min(xs), min(ys), max(xs), max(ys))
        return self._bounds

    def _scale(self) -> float:
        """1 + max |x| + max |y| over the vertices: what rounding errors scale with."""
        if self.is_empty:
            return 1.0
        xmin, ymin, xmax, ymax = self.bounds
        return 1.0 + max(-xmin, xmax) + max(-ymin, ymax)

    # ----- predicates ------------------------------------------------------------------------
    def contains(self, point: Sequence[float], tol: float = 0.0) -> bool:
        """Whether ``point`` lies in the polygon (exactly; with ``tol`` > 0, within ``tol`` metres)."""
        x, y = float(point[0]), float(point[1])
        if tol > 0.0:
            return _contains_within(self._pts, x, y, tol)
        return _contains_exact(self._pts, x, y)

    def contains_disk(self, centre: Sequence[float], radius: float) -> bool:
        """Whether the disk B2(centre, radius) lies in the polygon (exactly: float when the
        margin is clear, else rational, as the body verdict of the containment check)."""
        pts = self._pts
        n = len(pts)
        if n < 3:
            return False
        x, y = float(centre[0]), float(centre[1])
        r = float(radius)
        for k in range(n):
            ax, ay = pts[k]
            bx, by = pts[(k + 1) % n]
            ex, ey = bx - ax, by - ay
            cross = ex * (y - ay) - ey * (x - ax)
            need = r * math.hypot(ex, ey)
            error = 16 * _EPS * (abs(ex) + abs(ey)) * (abs(x) + abs(y) + abs(ax) + abs(ay) + r) + _UNDERFLOW_GUARD
            if cross - need > error:
                continue
            if cross - need < -error:
                return False
            # Too close to call in floats: distance to the edge's line >= r, in rationals.
            fax, fay, fx, fy = Fraction(ax), Fraction(ay), Fraction(bx) - Fraction(ax), Fraction(by) - Fraction(ay)
            exact_cross = fx * (Fraction(y) - fay) - fy * (Fraction(x) - fax)
            if exact_cross < 0 or exact_cross * exact_cross < Fraction(r) ** 2 * (fx * fx + fy * fy):
                return False
        return True

    def contains_points(self, points: np.ndarray, tol: float = 0.0) -> np.ndarray:
        """Vectorised float ``contains`` over an (K, 2) array of points (for grids and plots)."""
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        v = self.vertices
        n = v.shape[0]
        if n == 0:
            return np.zeros(len(pts), dtype=bool)
        if n <= 2:
            return np.array([_contains_within(self._pts, x, y, tol) for x, y in pts.tolist()], dtype=bool)
        edges = np.roll(v, -1, axis=0) - v
        lengths = np.hypot(edges[:, 0], edges[:, 1])
        rel = pts[:, None, :] - v[None, :, :]
        cross = edges[None, :, 0] * rel[:, :, 1] - edges[None, :, 1] * rel[:, :, 0]
        return np.all(cross >= -tol * lengths[None, :], axis=1)

    # ----- set operations --------------------------------------------------------------------
    def intersection(self, other: ConvexPolygon) -> ConvexPolygon:
        """P & Q, an outer polygon: the larger clipped by each edge line of the smaller
        (Sutherland-Hodgman), each clip outer as the module doc says."""
        if self._scale() > MAX_COORDINATE or other._scale() > MAX_COORDINATE:
            return self if len(self) <= len(other) else other  # outside the domain: an operand, outer
        if _use_kernels and len(self) >= 3 and len(other) >= 3:
            status, xy = _k.intersection(self._coords(), other._coords())
            if status == _k.DONE:
                return ConvexPolygon._wrap_xy(xy)
        p, q = self._pts, other._pts
        if not p or not q:
            return ConvexPolygon.empty()
        if len(p) == 1 or len(q) == 1:
            point, rest = (p, q) if len(p) == 1 else (q, p)
            inside = _contains_exact(rest, *point[0])
            return ConvexPolygon._wrap(point) if inside else ConvexPolygon.empty()
        if len(p) == 2 or len(q) == 2:
            # A segment is clipped as a thin polygon around it (outer; the exact overlap of
            # collinear segments is kept).
            return _thicken(p).intersection(_thicken(q))
        tol = _CLIP_REL_TOL * max(self._scale(), other._scale())
        pxmin, pymin, pxmax, pymax = self.bounds
        qxmin, qymin, qxmax, qymax = other.bounds
        if pxmin > qxmax + tol or qxmin > pxmax + tol or pymin > qymax + tol or qymin > pymax + tol:
            return ConvexPolygon.empty()
        box = (pxmin, pymin, pxmax, pymax)
        if len(q) > len(p):
            p, q = q, p  # clip by the polygon with fewer edges: fewer passes
            box = (qxmin, qymin, qxmax, qymax)
        out: tuple[Point, ...] = p
        nq = len(q)
        for k in range(nq):
            out = _clip(out, q[k], q[(k + 1) % nq], tol, box)
            if not out:
                return ConvexPolygon.empty()
        return ConvexPolygon._wrap(out)

    __and__ = intersection

    def minkowski(self, other: ConvexPolygon) -> ConvexPolygon:
        """P (+) Q = {p + q}: the edges of both merged by direction (exact order), each vertex
        sum taken at the outward corners of its rounding box, then made strictly convex."""
        if _use_kernels and (len(self) >= 2 or len(other) >= 2) and len(self) and len(other):
            status, xy = _k.minkowski(self._coords(), other._coords())
            if status == _k.DONE:
                return ConvexPolygon._wrap_xy(xy)
        p, q = self._pts, other._pts
        if not p or not q:
            return ConvexPolygon.empty()
        pe, qe = self._edge_list(), other._edge_list()
        if not pe and not qe:
            return ConvexPolygon._wrap(_convex_hull(_outward_sum_corners(p[0], q[0], (0, 1, 2, 3))))
        # Vertex p_i + q_j is taken at the corners of its rounding box that face the quadrants
        # of its outward normals (from the edge before to the edge after it); the exact
        # vertex is in that box (TwoSum gives the sign of each coordinate's rounding).
        corners: list[Point] = []
        append = corners.append
        nextafter, inf = math.nextafter, math.inf
        for (ux, uy), (wx, wy), q_in, q_out in _sum_boundary(p, pe, q, qe):
            sx, sy = ux + wx, uy + wy
            bx, by = sx - ux, sy - uy
            err_x = (ux - (sx - bx)) + (wx - bx)
            err_y = (uy - (sy - by)) + (wy - by)
            quadrant = q_in
            while True:
                if quadrant == 0 or quadrant == 3:
                    x = nextafter(sx, inf) if err_x > 0 else sx
                else:
                    x = nextafter(sx, -inf) if err_x < 0 else sx
                if quadrant <= 1:
                    y = nextafter(sy, inf) if err_y > 0 else sy
                else:
                    y = nextafter(sy, -inf) if err_y < 0 else sy
                append((x, y))
                if quadrant == q_out:
                    break
                quadrant = (quadrant + 1) % 4
        return ConvexPolygon._wrap(_convex_or_hull(corners))

    __add__ = minkowski

    def _edge_list(self) -> list[tuple]:
        """The edges as (dx, dy, half, start, end, normal quadrant), from the leftmost (then
        lowest) vertex, so that their directions increase through (-pi/2, 3pi/2]; half is 0
        for directions in (-pi/2, pi/2]; the quadrant is that of the outward normal
        (dy, -dx). Float differences have exact signs. A segment has two edges (there and
        back), a point none."""
        if self._edges is None:
            pts = self._pts
            n = len(pts)
            out = []
            if n > 1:
                k0 = pts.index(min(pts))
                ordered = pts[k0:] + pts[:k0]
                a = ordered[0]
                for b in ordered[1:] + ordered[:1]:
                    dx, dy = b[0] - a[0], b[1] - a[1]
                    # The outward normal (dy, -dx) by quadrant: 0 [0, pi/2), 1, 2, 3 (signs only).
                    if dy > 0:
                        quadrant = 0 if dx <= 0 else 3
                    elif dy < 0:
                        quadrant = 2 if dx >= 0 else 1
                    else:
                        quadrant = 3 if dx > 0 else 1
                    out.append((dx, dy, 0 if dx > 0 or (dx == 0 and dy > 0) else 1, a, b, quadrant))
                    a = b
            self._edges = out
        return self._edges

    def __neg__(self) -> ConvexPolygon:
        """Point reflection through the origin, {-p} (exact)."""
        return ConvexPolygon._wrap([(-x, -y) for x, y in self._pts])

    def simplify_outer(self, max_vertices: int) -> ConvexPolygon:
        """A polygon with at most ``max_vertices`` vertices that contains this one.

        Repeatedly removes the edge whose removal (extending its two neighbours to their
        meeting point) adds the least area; the meeting point is pushed outward until exact
        tests put the removed vertices inside the new polygon. Needs ``max_vertices >= 4``.
        """
        if max_vertices < 4:
            raise ValueError(f"simplify_outer needs max_vertices >= 4, got {max_vertices}")
        v = list(self._pts)
        rejected: set[Point] = set()
        while len(v) > max_vertices:
            best = None
            n = len(v)
            for i in range(n):
                a, b, c, d = v[i - 1], v[i], v[(i + 1) % n], v[(i + 2) % n]
                if (b, c) in rejected:
                    continue
                meet = _line_meet(a, b, c, d)
                if meet is None:
                    continue
                added = abs(_cross3(b, meet, c)) * 0.5
                if best is None or added < best[0]:
                    best = (added, i, meet)
            if best is None:
                break
            _, i, meet = best
            b, c = v[i], v[(i + 1) % len(v)]
            outer = _outward_meet(v[i - 1], b, c, v[(i + 2) % len(v)], meet)
            if outer is None:
                rejected.add((b, c))  # cannot be certified: leave this edge
                continue
            v[i] = outer
            del v[(i + 1) % len(v)]
            v = list(_convex_or_hull(v))
        return ConvexPolygon._wrap(v)

    def __repr__(self) -> str:
        return f"ConvexPolygon({list(self._pts)!r})"


def hull_of(polygons: Iterable[ConvexPolygon]) -> ConvexPolygon:
    """The convex hull of several polygons (empty ones ignored; exact)."""
    parts = [p for p in polygons if not p.is_empty]
    if not parts:
        return ConvexPolygon.empty()
    if len(parts) == 1:
        return parts[0]
    if _use_kernels:
        status, hull = _k.convex_hull(np.concatenate([p._coords() for p in parts]))
        if status == _k.DONE:
            return ConvexPolygon._wrap_xy(hull)
    return ConvexPolygon._wrap(_convex_hull([pt for p in parts for pt in p.points]))


def bearing_range(origin_set: ConvexPolygon, target_set: ConvexPolygon) -> Arc:
    """Directions of t - o for o in ``origin_set``, t in ``target_set`` (beta_min, beta_max of
    Li et al. 2023 eq. 9). The whole circle when the sets touch or overlap.

    The difference set is the hull of the vertex differences, so its extreme directions are
    among theirs. Relative to one of those differences (never to the centroids' difference,
    which is zero when the centroids coincide), the directions all fit in a wedge narrower
    than pi exactly when the difference set misses the origin; otherwise the whole circle.
    """
    if origin_set.is_empty or target_set.is_empty:
        raise ValueError("bearing_range of an empty set")
    if origin_set._scale() + target_set._scale() > MAX_COORDINATE:
        return FULL_CIRCLE  # outside the domain, where products of differences could overflow
    if _use_kernels:
        status, full, start, end = _k.bearing_range(origin_set._coords(), target_set._coords())
        if status == _k.DONE:
            return FULL_CIRCLE if full else Arc.from_bounds(start, end)
    o_pts, t_pts = origin_set.points, target_set.points
    tol = _CLIP_REL_TOL * (origin_set._scale() + target_set._scale())
    pairs = None
    if len(o_pts) * len(t_pts) > 64:
        # Many pairs: the vertices t_i - o_j of the difference set T (+) (-O), n + m of them,
        # found by the sum's boundary walk, are cheaper than all n * m.
        minus_origin = -origin_set
        te, oe = target_set._edge_list(), minus_origin._edge_list()
        if te or oe:
            pairs = [(t, (-m[0], -m[1])) for t, m, _, _ in _sum_boundary(t_pts, te, minus_origin.points, oe)]
    if pairs is None:
        pairs = [(t, o) for t in t_pts for o in o_pts]
    rx = ry = 0.0
    lo = hi = 0.0
    d2min = math.inf
    atan2 = math.atan2
    for (px, py), (qx, qy) in pairs:
        dx, dy = px - qx, py - qy
        if rx == 0.0 and ry == 0.0:
            rx, ry = dx, dy  # the reference: the first difference (zero only if the sets meet)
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
    # Vertex differences of nearby floats are exact (Sterbenz), else relatively within 1 ulp;
    # the angles carry a few ulps of pi from atan2, the products and the sum. Widen by the
    # relative part (tol / d, far above the differences' error) and 16 ulps of pi.
    margin = 8 * tol / dmin + 16 * _EPS * 2 * math.pi
    ref = atan2(ry, rx)
    return Arc.from_bounds(ref + lo - margin, ref + hi + margin)


# ----- helpers --------------------------------------------------------------------------------
def _down(x: float) -> float:
    return math.nextafter(x, -math.inf)


def _up(x: float) -> float:
    return math.nextafter(x, math.inf)


def _convex_hull(points: Sequence[Point]) -> tuple[Point, ...]:
    """The exact convex hull, strictly convex and CCW from the leftmost (then lowest) vertex
    (Andrew's monotone chain with an exact orientation test)."""
    pts = sorted(set(points))
    if len(pts) <= 2:
        return tuple(pts)

    def chain(seq):
        out: list[Point] = []
        for p in seq:
            while len(out) >= 2 and orient(*out[-2], *out[-1], *p) <= 0:
                out.pop()
            out.append(p)
        return out

    lower = chain(pts)
    upper = chain(reversed(pts))
    return tuple(lower[:-1] + upper[:-1])


def _convex_or_hull(cycle: list[Point]) -> tuple[Point, ...]:
    """The points of a cyclic list as a strictly convex CCW polygon: the list itself when
    exact tests show it already is one (every turn strictly left, but for points strictly
    inside a straight run, which are dropped; the edge directions winding once), else its
    exact hull. The common case costs one orientation test per vertex."""
    n = len(cycle)
    if n < 3:
        return _convex_hull(cycle)
    kept: list[Point] = []
    a = cycle[-2]
    b = cycle[-1]
    if a == b:
        return _convex_hull(cycle)
    ax, ay = a
    bx, by = b
    changes = 0
    half = -1  # of the edge from the last kept point to b
    for c in cycle:
        cx, cy = c
        if cx == bx and cy == by:
            continue  # a repeated point
        left = (bx - ax) * (cy - ay)
        right = (by - ay) * (cx - ax)
        if left - right > _ORIENT_FILTER * (abs(left) + abs(right)) + _UNDERFLOW_GUARD or orient(
            ax, ay, bx, by, cx, cy
        ) > 0:
            kept.append(b)
            # The edge b -> c leaves a kept vertex: count the changes of its half-plane.
            dy = cy - by
            new_half = 0 if dy > 0 or (dy == 0 and cx > bx) else 1
            if half >= 0 and new_half != half:
                changes += 1
            half = new_half
            ax, ay = bx, by
        elif not (orient(ax, ay, bx, by, cx, cy) == 0 and min(ax, cx) <= bx <= max(ax, cx)
                  and min(ay, cy) <= by <= max(ay, cy) and (ax, ay) != (cx, cy)):  # fmt: skip
            return _convex_hull(cycle)
        # (a point strictly inside a straight run is dropped: the boundary is the same, and
        # the edge's direction is that of the run)
        b, bx, by = c, cx, cy
    m = len(kept)
    if m < 3:
        return _convex_hull(cycle)
    # The first vertex was tested against cycle[-2], which may have been dropped (same line);
    # close the count of half-plane changes over the edge back to the first kept vertex's.
    first_x, first_y = kept[0]
    second_x, second_y = kept[1]
    dy = second_y - first_y
    first_half = 0 if dy > 0 or (dy == 0 and second_x > first_x) else 1
    if first_half != half:
        changes += 1
    return tuple(kept) if changes == 2 else _convex_hull(cycle)


def _if_winding_once(cycle: list[Point]) -> tuple[Point, ...] | None:
    """A cycle of strict left turns as a polygon if its edge directions wind once around
    (then it is strictly convex); else None."""
    m = len(cycle)
    if m < 3:
        return None
    changes = 0
    px, py = cycle[-1]
    previous = _half(cycle[-2], cycle[-1])
    for qx, qy in cycle:
        dy = qy - py
        half = 0 if dy > 0 or (dy == 0 and qx > px) else 1
        changes += half != previous
        previous = half
        px, py = qx, qy
    return tuple(cycle) if changes == 2 else None


def _clip(
    pts: tuple[Point, ...], a: Point, b: Point, tol: float, box: tuple[float, float, float, float]
) -> tuple[Point, ...]:
    """The convex polygon ``pts`` cut by the half-plane left of a->b, outer (module doc).

    Vertices within ``tol`` of the line are kept. A crossing point is placed where the edge
    meets the line moved ``tol`` outward, then pushed off the edge's own line until an exact
    test puts it on or outside that line and outside the clipping line; the exact hull of
    the kept and new points is then a superset of the exact cut (docs/soundness.md).
    ``box`` holds ``pts`` (the subject's bounds before any cut): a line that leaves the
    whole box inside cannot cut.
    """
    ax, ay = a
    ex, ey = b[0] - ax, b[1] - ay
    length = _edge_length(ex, ey)
    if length == 0.0:
        return pts
    nx, ny = -ey / length, ex / length  # inward unit normal of a CCW edge
    # The box corner deepest on the outer side of the line.
    cx = box[0] if nx > 0 else box[2]
    cy = box[1] if ny > 0 else box[3]
    if (cx - ax) * nx + (cy - ay) * ny >= -tol:
        return pts
    dist = [(x - ax) * nx + (y - ay) * ny for x, y in pts]
    if min(dist) >= -tol:
        return pts
    if max(dist) < -tol:
        return ()
    kept: list[Point] = []
    crossings: list[int] = []
    m = len(pts)
    for i in range(m):
        d0, d1 = dist[i], dist[(i + 1) % m]
        if d0 >= -tol:
            kept.append(pts[i])
        if (d0 >= -tol) != (d1 >= -tol):
            u, w = pts[i], pts[(i + 1) % m]
            t = (d0 + tol) / (d0 - d1)
            crossing = _outward_crossing(u, w, t, a, b)
            crossings.append(len(kept))
            kept.append(crossing if crossing is not None else (w if d0 >= -tol else u))
    if m >= 3 and len(crossings) == 2:
        repaired = _repair_cut(kept, crossings)
        if repaired is not None:
            return repaired
    return _convex_or_hull(kept)


def _repair_cut(cycle: list[Point], crossings: list[int]) -> tuple[Point, ...] | None:
    """A strictly convex CCW polygon with one run of vertices replaced by two new points,
    made strictly convex again: only the turns at and next to the new points can fail, and
    a failing old vertex there is reflex or flat, so dropping it only adds area (exact
    tests). None when a new point itself fails (the caller takes the hull)."""
    n = len(cycle)
    # Rotate so that the two new points are the last two: [run..., c_out, c_in].
    k = crossings[0]
    if crossings[1] != (k + 1) % n:
        k = crossings[1]
        if crossings[0] != (k + 1) % n:
            return None
    run = cycle[k + 2:] + cycle[:k] if k + 2 <= n else cycle[(k + 2) % n:k]
    c_out, c_in = cycle[k], cycle[(k + 1) % n]
    while len(run) >= 2 and orient(*run[-2], *run[-1], *c_out) <= 0:
        run.pop()
    while len(run) >= 2 and orient(*c_in, *run[0], *run[1]) <= 0:
        run.pop(0)
    if len(run) < 2:
        return None
    if orient(*run[-1], *c_out, *c_in) <= 0 or orient(*c_out, *c_in, *run[0]) <= 0:
        return None
    # All turns are now strict left turns; convex if the edges wind once.
    return _if_winding_once(run + [c_out, c_in])


def _outward_crossing(u: Point, w: Point, t: float, a: Point, b: Point) -> Point | None:
    """u + t (w - u), pushed right of u->w until exactly on or right of it and right of a->b;
    None if that cannot be certified (the caller keeps the outer end point instead)."""
    (ux, uy), (wx, wy) = u, w
    ex, ey = wx - ux, wy - uy
    length = _edge_length(ex, ey)
    if length == 0.0:
        return None
    cx, cy = ux + t * ex, uy + t * ey
    nx, ny = ey / length, -ex / length  # outward (right-hand) unit normal of u->w
    # 16 ulps of the operands' scale: enough for the float filter to certify the side at once.
    step = 16 * _EPS * (abs(ux) + abs(uy) + abs(wx) + abs(wy)) + 1e-300
    for _ in range(40):
        px, py = cx + step * nx, cy + step * ny
        if orient(ux, uy, wx, wy, px, py) <= 0:
            return (px, py) if orient(a[0], a[1], b[0], b[1], px, py) < 0 else None
        step *= 4.0
    return None


def _check_domain(name: str, magnitude: float) -> None:
    if not magnitude <= MAX_COORDINATE:
        raise ValueError(f"{name} needs coordinates and radii within {MAX_COORDINATE:g} m, got {magnitude}")


def _edge_length(ex: float, ey: float) -> float:
    """|(ex, ey)|: sqrt(ex^2 + ey^2) (the same floats as the kernels'; ``math.hypot`` rounds
    differently from libm's), scaled where the squares could overflow or underflow."""
    length = math.sqrt(ex * ex + ey * ey)
    if 1e-150 < length < 1e150:
        return length
    s = max(abs(ex), abs(ey))
    if s == 0.0:
        return 0.0
    u, w = ex / s, ey / s
    return s * math.sqrt(u * u + w * w)


def _thicken(pts: Sequence[Point]) -> ConvexPolygon:
    """A polygon (>= 3 vertices) containing the point or segment ``pts``: the hull of the
    corners of a box around each end point, rounded outward."""
    g = guard(max(abs(c) for p in pts for c in p))
    corners = []
    for x, y in pts:
        x0, x1, y0, y1 = _down(x - g), _up(x + g), _down(y - g), _up(y + g)
        corners.extend(((x0, y0), (x1, y0), (x1, y1), (x0, y1)))
    return ConvexPolygon._wrap(_convex_hull(corners))


def _sum_boundary(
    p: tuple[Point, ...], pe: list[tuple], q: tuple[Point, ...], qe: list[tuple]
) -> list[tuple[Point, Point, int, int]]:
    """The vertices p_i + q_j of P (+) Q as (p_i, q_j, quadrant in, quadrant out), CCW from
    the sum of the leftmost vertices: each step takes the edge of least direction from P or
    Q (both when parallel; the order decided exactly), and a vertex carries the quadrants of
    the outward normals of the edges before and after it. ``pe``, ``qe``: the polygons'
    ``_edge_list``s, not both empty."""
    np_, nq = len(pe), len(qe)
    i = j = 0
    pi = pe[0][3] if np_ else p[0]
    qj = qe[0][3] if nq else q[0]
    last = pe[-1] if not nq or (np_ and _edge_order(qe[-1], pe[-1]) < 0) else qe[-1]
    q_in = last[5]
    out = []
    while i < np_ or j < nq:
        if i < np_ and j < nq:
            e, f = pe[i], qe[j]
            if e[2] != f[2]:
                order = -1 if e[2] < f[2] else 1
            else:
                # The turn from e to f, filtered as in ``predicates.cross_sign``.
                left, right = e[0] * f[1], e[1] * f[0]
                bound = _CROSS_FILTER * (abs(left) + abs(right)) + _UNDERFLOW_GUARD
                if left - right > bound:
                    order = -1
                elif left - right < -bound:
                    order = 1
                else:
                    order = -cross_sign(*e[3], *e[4], *f[3], *f[4])
        else:
            order = -1 if i < np_ else 1
        q_out = pe[i][5] if order <= 0 else qe[j][5]
        out.append((pi, qj, q_in, q_out))
        if order <= 0:
            pi = pe[i][4]
            i += 1
        if order >= 0:
            qj = qe[j][4]
            j += 1
        q_in = q_out
    return out


def _edge_order(e: tuple, f: tuple) -> int:
    """-1 if edge e's direction comes first in (-pi/2, 3pi/2], +1 if f's does, 0 if parallel
    (exact; edges as ``_edge_list`` gives them)."""
    if e[2] != f[2]:
        return -1 if e[2] < f[2] else 1
    return -cross_sign(*e[3], *e[4], *f[3], *f[4])


def _half(a: Point, b: Point) -> int:
    """0 if the direction a->b is in [0, pi), else 1 (signs of float differences are exact)."""
    dy = b[1] - a[1]
    return 0 if dy > 0 or (dy == 0 and b[0] > a[0]) else 1


_CORNER_SIGNS = ((1, 1), (-1, 1), (-1, -1), (1, -1))


def _outward_sum_corners(u: Point, w: Point, quadrants: Iterable[int]) -> list[Point]:
    """Corners of the rounding box of u + w that face the given quadrants: the exact sum is
    in that box, and each corner is the box's extreme point for directions in its quadrant."""
    sx, sy = u[0] + w[0], u[1] + w[1]
    ex, ey = two_sum_error_sign(u[0], w[0], sx), two_sum_error_sign(u[1], w[1], sy)
    x_lo, x_hi = (_down(sx) if ex < 0 else sx), (_up(sx) if ex > 0 else sx)
    y_lo, y_hi = (_down(sy) if ey < 0 else sy), (_up(sy) if ey > 0 else sy)
    out = []
    for q in quadrants:
        gx, gy = _CORNER_SIGNS[q]
        out.append((x_hi if gx > 0 else x_lo, y_hi if gy > 0 else y_lo))
    return out


def _cross3(o: Point, a: Point, b: Point) -> float:
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


def _contains_exact(pts: Sequence[Point], x: float, y: float) -> bool:
    n = len(pts)
    if n == 0:
        return False
    if n == 1:
        return pts[0] == (x, y)
    if n == 2:
        (ax, ay), (bx, by) = pts
        return (orient(ax, ay, bx, by, x, y) == 0 and min(ax, bx) <= x <= max(ax, bx)
                and min(ay, by) <= y <= max(ay, by))  # fmt: skip
    for k in range(n):
        ax, ay = pts[k]
        bx, by = pts[(k + 1) % n]
        if orient(ax, ay, bx, by, x, y) < 0:
            return False
    return True


def _contains_within(pts: Sequence[Point], x: float, y: float, tol: float) -> bool:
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


def _line_meet(a: Point, b: Point, c: Point, d: Point) -> Point | None:
    """Meeting point of line a->b extended forward and line c->d extended backward, if the
    turn from a->b to c->d is less than pi (else None)."""
    rx, ry = b[0] - a[0], b[1] - a[1]
    sx, sy = d[0] - c[0], d[1] - c[1]
    denom = rx * sy - ry * sx
    if denom <= 0:
        return None
    t = ((c[0] - a[0]) * sy - (c[1] - a[1]) * sx) / denom
    if not 1.0 <= t < math.inf:
        return None  # behind b, or (a subnormal denominator) beyond every float
    meet = (a[0] + t * rx, a[1] + t * ry)
    return meet if math.isfinite(meet[0]) and math.isfinite(meet[1]) else None


def _outward_meet(a: Point, b: Point, c: Point, d: Point, meet: Point) -> Point | None:
    """``meet`` pushed outward until exact tests put b and c in the triangle a, meet, d (so
    replacing b and c by it only adds area); None if that cannot be certified."""
    ex, ey = b[0] - a[0], b[1] - a[1]
    fx, fy = d[0] - c[0], d[1] - c[1]
    le, lf = math.hypot(ex, ey), math.hypot(fx, fy)
    nx, ny = ey / le + fy / lf, -ex / le - fx / lf  # the sum of the two outward normals
    norm = math.hypot(nx, ny)
    if norm == 0.0:
        return None
    nx, ny = nx / norm, ny / norm
    step = 4 * _EPS * (abs(meet[0]) + abs(meet[1])) + 1e-300
    for _ in range(40):
        m = (meet[0] + step * nx, meet[1] + step * ny)
        if not (math.isfinite(m[0]) and math.isfinite(m[1])):
            return None
        if _in_triangle(b, a, m, d) and _in_triangle(c, a, m, d):
            return m
        step *= 4.0
    return None


def _in_triangle(p: Point, a: Point, b: Point, c: Point) -> bool:
    """Whether p is in the CCW triangle a, b, c, boundary included (exact)."""
    return orient(*a, *b, *p) >= 0 and orient(*b, *c, *p) >= 0 and orient(*c, *a, *p) >= 0


def _signed_area(pts: Sequence[Point]) -> float:
    n = len(pts)
    total = 0.0
    for i in range(n):
        x0, y0 = pts[i]
        x1, y1 = pts[(i + 1) % n]
        total += x0 * y1 - x1 * y0
    return 0.5 * total

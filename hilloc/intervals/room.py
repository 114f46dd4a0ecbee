"""The localization tests of Kieffer et al. 2000 (Sec. 3-4) for a robot with a belt of range sensors.

- ``RoomMap``: oriented segments whose reflecting face is on the left (eq. 2), given as closed
  loops (the outer wall counter-clockwise, pillars clockwise), so that the winding number of
  eq. (11)-(12) is 1 in the free space and 0 elsewhere.
- ``SensorRing``: sensor positions, headings and half-apertures in the robot frame (Sec. 2.1).
- Remoteness of the map from a sensor's emission cone, as a point function (Table A.1, any
  ``math``-like module so tests can run it in high precision) and as an inclusion function over
  boxes of configurations (Table B.1 with Kearfott's chi, eq. 19), min over segments (eq. 10).
- The inclusion tests ``dat_i`` (eq. 17), ``in_room`` (eq. 20) and ``leg_in_i`` (Prop. 1), as
  families of ``inclusion.Leaf`` that the paver evaluates on batches of boxes.

Note on Table A.1/B.1: their first line returns +inf when det(ab, as) >= 0, which contradicts
eq. (2) and (5) (finite remoteness needs s on the reflecting, left side, det >= 0) and eq. (A.1)
(the distance det(ab, as)/|ab| is then positive); we follow eq. (2) and (5).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from hilloc.intervals import boolean as b
from hilloc.intervals import kernels
from hilloc.intervals.boxes import IntervalArray, down, up
from hilloc.intervals.inclusion import Leaf

X, Y, THETA = 0, 1, 2
#: Position error (m per m of radius) of a robot-frame point rebuilt from its rounded polar form.
POLAR_SLACK = 1e-15


@dataclass(frozen=True)
class RoomMap:
    """Oriented segments a_j -> b_j (arrays of shape (n_w,)), reflecting face on the left."""

    ax: np.ndarray
    ay: np.ndarray
    bx: np.ndarray
    by: np.ndarray

    @classmethod
    def from_loops(cls, loops: Sequence[Sequence[tuple[float, float]]]) -> RoomMap:
        """Closed polygons, each a vertex list (last vertex joins the first)."""
        segments = []
        for k, loop in enumerate(loops):
            if len(loop) < 3:
                raise ValueError(f"loop {k}: expected at least 3 vertices, got {len(loop)}")
            for i, a in enumerate(loop):
                c = loop[(i + 1) % len(loop)]
                if tuple(a) == tuple(c):
                    raise ValueError(f"loop {k}: vertex {i} repeats the next one {tuple(a)}")
                segments.append((*a, *c))
        s = np.array(segments, dtype=float)
        return cls(s[:, 0].copy(), s[:, 1].copy(), s[:, 2].copy(), s[:, 3].copy())

    def __post_init__(self) -> None:
        abx, aby = self.bx - self.ax, self.by - self.ay
        exact = all(Fraction(float(b1)) - Fraction(float(a1)) == Fraction(float(d))
                    for a1, b1, d in zip(np.r_[self.ax, self.ay], np.r_[self.bx, self.by], np.r_[abx, aby],
                                         strict=True))  # fmt: skip
        if exact:  # the segment vectors are floats exactly: multiply by them as constants
            vx, vy = abx[None, :], aby[None, :]
        else:
            vx = IntervalArray.point(self.bx[None, :]) - self.ax[None, :]
            vy = IntervalArray.point(self.by[None, :]) - self.ay[None, :]
        exact_x, exact_y = IntervalArray.point(abx[None, :]), IntervalArray.point(aby[None, :])
        norm = (exact_x.square() + exact_y.square()).sqrt() if exact else (vx.square() + vy.square()).sqrt()
        object.__setattr__(self, "ab_x", vx)
        object.__setattr__(self, "ab_y", vy)
        object.__setattr__(self, "ab_norm", norm)
        # The segment arguments of kernels.remoteness_within: a, b, ab's and |ab|'s ends, exactness.
        ends = [np.ascontiguousarray(np.reshape(e, -1), dtype=float) for v in (vx, vy, norm)
                for e in ((v.lo, v.hi) if isinstance(v, IntervalArray) else (v, v))]  # fmt: skip
        coords = [np.ascontiguousarray(c, dtype=float) for c in (self.ax, self.ay, self.bx, self.by)]
        object.__setattr__(self, "kernel_segments", (*coords, *ends, exact))

    @property
    def size(self) -> int:
        return len(self.ax)

    def segments(self) -> np.ndarray:
        """(n_w, 2, 2): [[a], [b]] per segment."""
        return np.stack((np.column_stack((self.ax, self.ay)), np.column_stack((self.bx, self.by))), axis=1)


@dataclass(frozen=True)
class SensorRing:
    """Range sensors in the robot frame: positions (x~, y~), headings theta~, half-apertures gamma."""

    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    half_aperture: np.ndarray

    def __post_init__(self) -> None:
        if np.any(self.half_aperture <= 0) or np.any(self.half_aperture >= math.pi / 2):
            raise ValueError("half-apertures must lie in (0, pi/2) (eq. 4 needs it)")

    @property
    def size(self) -> int:
        return len(self.x)

    def world_poses(self, pose: Sequence[float], lib=math) -> list[tuple]:
        """(s_x, s_y, u1, u2) per sensor for a point configuration (eq. 1 and 3)."""
        xc, yc, th = pose
        out = []
        for xs, ys, hd, ga in zip(self.x, self.y, self.heading, self.half_aperture, strict=True):
            xs, ys, hd, ga = (lib.mpf(float(v)) if hasattr(lib, "mpf") else float(v) for v in (xs, ys, hd, ga))
            sx = xc + lib.cos(th) * xs - lib.sin(th) * ys
            sy = yc + lib.sin(th) * xs + lib.cos(th) * ys
            u1 = (lib.cos(th + hd - ga), lib.sin(th + hd - ga))
            u2 = (lib.cos(th + hd + ga), lib.sin(th + hd + ga))
            out.append((sx, sy, u1, u2))
        return out


def _det(ux, uy, vx, vy):
    return ux * vy - uy * vx


def point_remoteness(sx, sy, u1, u2, room: RoomMap, lib=math):
    """Table A.1 for every segment (and the apex on the segment, which eq. (5) puts at 0, Table A.1
    not), then eq. (10): the remoteness of the map from one cone.

    Works with floats (``lib=math``) or high-precision numbers (``lib=mpmath``).
    """
    conv = (lambda v: lib.mpf(float(v))) if hasattr(lib, "mpf") else float
    best = math.inf
    for ax, ay, bx, by in zip(room.ax, room.ay, room.bx, room.by, strict=True):
        ax, ay, bx, by = conv(ax), conv(ay), conv(bx), conv(by)
        abx, aby = bx - ax, by - ay
        asx, asy = sx - ax, sy - ay
        det_ab_as = _det(abx, aby, asx, asy)
        if det_ab_as < 0:  # s not on the reflecting side (eq. 2, 5)
            continue
        sax, say, sbx, sby = ax - sx, ay - sy, bx - sx, by - sy
        candidates = []
        between = abx * sax + aby * say <= 0 and abx * sbx + aby * sby >= 0
        if between and abx * u1[0] + aby * u1[1] <= 0 and abx * u2[0] + aby * u2[1] >= 0:
            candidates.append(det_ab_as / lib.sqrt(abx * abx + aby * aby))
        if between and det_ab_as == 0:  # the apex on [a, b] is in the cone: eq. (5) gives 0
            candidates.append(det_ab_as)
        for vx, vy in ((sax, say), (sbx, sby)):
            if _det(*u1, vx, vy) >= 0 and _det(*u2, vx, vy) <= 0:
                candidates.append(lib.sqrt(vx * vx + vy * vy))
        for u in (u1, u2):
            if _det(sax, say, *u) >= 0 and _det(sbx, sby, *u) <= 0:
                den = abs(_det(abx, aby, *u))
                if den > 0:
                    candidates.append(abs(det_ab_as) / den)
        if candidates:
            best = min(best, min(candidates))
    return best


def point_ranges(room: RoomMap, ring: SensorRing, pose: Sequence[float], lib=math) -> list:
    """The remoteness r_i(p) of eq. (10) for every sensor of the ring at configuration ``pose``."""
    return [point_remoteness(sx, sy, u1, u2, room, lib) for sx, sy, u1, u2 in ring.world_poses(pose, lib)]


# ---------------------------------------------------------------- interval versions (Sec. 4.2)


def _polar(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return np.hypot(x, y), np.arctan2(y, x)


def _offset_points(lo: np.ndarray, hi: np.ndarray, rows: np.ndarray, radius: np.ndarray, angle: np.ndarray):
    """Box of c + R(theta) * radius * (cos angle, sin angle) for the boxes ``rows`` (eq. 1).

    Written in polar form so theta occurs once per coordinate: the range is then exact up to
    rounding. ``radius`` and ``angle`` come from ``np.hypot``/``np.arctan2`` of the robot-frame
    point (a few ulps off), so the result is widened by ``POLAR_SLACK`` per metre of radius.
    """
    theta = IntervalArray(lo[rows, THETA], hi[rows, THETA]) + angle
    slack = POLAR_SLACK * (1.0 + radius)
    px = IntervalArray(lo[rows, X], hi[rows, X]) + theta.cos().scale(radius) + IntervalArray(-slack, slack)
    py = IntervalArray(lo[rows, Y], hi[rows, Y]) + theta.sin().scale(radius) + IntervalArray(-slack, slack)
    return px, py


def remoteness_boxes(sx: IntervalArray, sy: IntervalArray, heading: IntervalArray, half_aperture: np.ndarray,
                     room: RoomMap, within: np.ndarray | None = None, floor: np.ndarray | None = None,
                     compiled: bool = kernels.AVAILABLE) -> IntervalArray:  # fmt: skip
    """Table B.1 with Kearfott's chi, min over the map (eq. 10), for P sensor boxes (arrays (P,)).

    ``heading`` encloses theta + theta~_i; the cone edges are heading -+ half_aperture (eq. 3).
    Returns an interval per sensor box that contains r_i(p) for every p of the box.

    With ``within`` (P,), segments whose distance from the sensor box surely exceeds ``within``
    are skipped (they can only raise r_i above ``within``). The result then still contains r_i
    wherever r_i <= within, and lies above ``within`` wherever it misses r_i: exactly what
    dat_i needs with within = the upper bound of [d_i], for the same decisions at less work.

    A cone whose apex may lie on a segment (det(ab, as) = 0 and s in [a, b]) has remoteness 0
    there (eq. 5: s is a point of [a, b] in the cone), which Table B.1's tests miss. Without
    ``floor`` (or where floor <= 0) the lower end is then lowered to 0. With ``floor`` (P,) > 0
    (dat_i's lower bound of [d_i], which r_i = 0 misses), the upper end is raised to +inf instead,
    unless it is below ``floor`` already: the result contains r_i at every point but those apices,
    and where it misses them it is not inside [floor, .] (so dat_i is not 1) and dat_i's 0 stays
    exact (those apices fail [d_i] anyway).
    ``compiled``: with ``within``, run ``kernels.remoteness_within`` (the same floats, faster).
    """
    u1a = heading - half_aperture
    u2a = heading + half_aperture
    cones = (sx, sy, u1a.cos(), u1a.sin(), u2a.cos(), u2a.sin())
    if within is not None and compiled:
        shape = np.shape(sx.lo)
        ends = [_kernel_array(e, shape) for c in cones for e in (c.lo, c.hi)]
        floors = _kernel_array(-np.inf if floor is None else floor, shape)
        lo, hi = kernels.remoteness_within(*ends, _kernel_array(within, shape), floors, *room.kernel_segments)
        return IntervalArray(lo, hi)
    seg = (room.ax, room.ay, room.bx, room.by, _row(room.ab_x), _row(room.ab_y), _row(room.ab_norm))
    if within is None:
        col = (slice(None), None)
        r_lo, r_hi, apex = _segment_remoteness(*(c[col] for c in cones), *(_row_broadcast(v) for v in seg))
        return _apex_at_zero(r_lo.min(axis=1), r_hi.min(axis=1), apex.any(axis=1), floor)
    xmin, xmax = np.minimum(room.ax, room.bx), np.maximum(room.ax, room.bx)
    ymin, ymax = np.minimum(room.ay, room.by), np.maximum(room.ay, room.by)
    gap_x = np.maximum(0.0, np.maximum(xmin[None, :] - sx.hi[:, None], sx.lo[:, None] - xmax[None, :]))
    gap_y = np.maximum(0.0, np.maximum(ymin[None, :] - sy.hi[:, None], sy.lo[:, None] - ymax[None, :]))
    # A lower bound of the distance: the gaps are exact differences up to rounding, so keep a margin.
    near = gap_x * gap_x + gap_y * gap_y <= (within[:, None] * (1 + 1e-9) + 1e-9) ** 2
    pair, segment = np.nonzero(near)
    out_lo, out_hi = np.full(len(sx.lo), np.inf), np.full(len(sx.lo), np.inf)
    out_apex = np.zeros(len(sx.lo), dtype=bool)
    if len(pair):
        r_lo, r_hi, apex = _segment_remoteness(*(c[pair] for c in cones), *(_take(v, segment) for v in seg))
        starts = np.flatnonzero(np.r_[True, pair[1:] != pair[:-1]])
        out_lo[pair[starts]] = np.minimum.reduceat(r_lo, starts)
        out_hi[pair[starts]] = np.minimum.reduceat(r_hi, starts)
        out_apex[pair[starts]] = np.logical_or.reduceat(apex, starts)
    return _apex_at_zero(out_lo, out_hi, out_apex, floor)


def _apex_at_zero(lo: np.ndarray, hi: np.ndarray, apex: np.ndarray, floor: np.ndarray | None) -> IntervalArray:
    """The remoteness 0 of a cone whose apex may lie on a segment, ``floor`` as in remoteness_boxes."""
    floor = np.full(len(lo), -np.inf) if floor is None else np.broadcast_to(floor, np.shape(lo))
    lo = np.where(apex & (floor <= 0), np.minimum(lo, 0.0), lo)
    hi = np.where(apex & (floor > 0) & (hi >= floor), np.inf, hi)
    return IntervalArray(lo, hi)


def _kernel_array(a, shape: tuple[int, ...]) -> np.ndarray:
    """``a`` as a contiguous float64 array of ``shape`` (itself when it is one already)."""
    if isinstance(a, np.ndarray) and a.shape == shape and a.dtype == np.float64 and a.flags.c_contiguous:
        return a
    return np.ascontiguousarray(np.broadcast_to(a, shape), dtype=float)


def _row(v):
    return v if isinstance(v, IntervalArray) else np.asarray(v)


def _row_broadcast(v):
    if isinstance(v, IntervalArray):
        return IntervalArray(np.reshape(v.lo, (1, -1)), np.reshape(v.hi, (1, -1)))
    return np.reshape(v, (1, -1))


def _take(v, index: np.ndarray):
    if isinstance(v, IntervalArray):
        return IntervalArray(np.reshape(v.lo, -1)[index], np.reshape(v.hi, -1)[index])
    return np.reshape(v, -1)[index]


def _segment_remoteness(sx, sy, u1x, u1y, u2x, u2y, ax, ay, bx, by, abx, aby, ab_norm):
    """Table B.1 for each (cone, segment) of broadcast arrays; returns (lo, hi) of r_ij and whether
    the cone's apex may lie on the segment (det(ab, as) = 0, s in [a, b]: r_ij = 0 there, which the
    interval does not hold)."""
    sax, say = IntervalArray.point(ax) - sx, IntervalArray.point(ay) - sy
    sbx, sby = IntervalArray.point(bx) - sx, IntervalArray.point(by) - sy
    det_ab_as = _times(sax, aby) - _times(say, abx)  # det(ab, as) = -det(ab, sa)
    # r_h: the foot of the perpendicular, eq. (6) and (A.1).
    between = b.logical_and(_dot(abx, aby, sax, say).nonpositive(), _dot(abx, aby, sbx, sby).positive())
    t_h = b.logical_and(between, b.logical_and(_dot(abx, aby, u1x, u1y).nonpositive(),
                                               _dot(abx, aby, u2x, u2y).positive()))  # fmt: skip
    apex = (det_ab_as.lo <= 0) & (det_ab_as.hi >= 0) & (between != b.FALSE)
    d_line = _divide_nonneg(IntervalArray(np.maximum(det_ab_as.lo, 0.0), np.maximum(det_ab_as.hi, 0.0)), ab_norm)
    r_lo, r_hi = _chi_inf(t_h, d_line)
    # The four cone-edge / segment-end determinants serve eq. (7) and (8) both.
    d1a, d2a = _det_ia(u1x, u1y, sax, say), _det_ia(u2x, u2y, sax, say)
    d1b, d2b = _det_ia(u1x, u1y, sbx, sby), _det_ia(u2x, u2y, sbx, sby)
    # r_a, r_b: the segment's ends inside the cone, eq. (7).
    for vx, vy, d1, d2 in ((sax, say, d1a, d2a), (sbx, sby, d1b, d2b)):
        t_v = b.logical_and(d1.positive(), d2.nonpositive())
        lo_v, hi_v = _chi_inf(t_v, (vx.square() + vy.square()).sqrt())
        r_lo, r_hi = np.minimum(r_lo, lo_v), np.minimum(r_hi, hi_v)
    # r_h1, r_h2: the cone's edges crossing the segment, eq. (8) (det(sa, u) = -det(u, sa)) and (A.2).
    num = det_ab_as.abs()
    for ux, uy, da, db in ((u1x, u1y, d1a, d1b), (u2x, u2y, d2a, d2b)):
        t_u = b.logical_and(da.nonpositive(), db.positive())
        den = (_times(uy, abx) - _times(ux, aby)).abs()
        lo_u, hi_u = _chi_inf(t_u, _divide_nonneg(num, den))
        r_lo, r_hi = np.minimum(r_lo, lo_u), np.minimum(r_hi, hi_u)
    return (*_chi_inf(det_ab_as.positive(), IntervalArray(r_lo, r_hi)), apex)


def _chi_inf(t: np.ndarray, y: IntervalArray) -> tuple[np.ndarray, np.ndarray]:
    """chi(t, [y], +inf) of eq. (19): [y] if t, [+inf] if not, [y.lo, +inf] if unknown."""
    return np.where(t == b.FALSE, np.inf, y.lo), np.where(t == b.TRUE, y.hi, np.inf)


def _times(x: IntervalArray, c) -> IntervalArray:
    """x * c for a segment constant c: a float array when the map's vectors are exact, else intervals."""
    return x.scale(c) if not isinstance(c, IntervalArray) else x * c


def _dot(cx, cy, vx: IntervalArray, vy: IntervalArray) -> IntervalArray:
    return _times(vx, cx) + _times(vy, cy)


def _det_ia(ux: IntervalArray, uy: IntervalArray, vx: IntervalArray, vy: IntervalArray) -> IntervalArray:
    return ux * vy - uy * vx


def _divide_nonneg(num: IntervalArray, den: IntervalArray) -> IntervalArray:
    """num / den for num >= 0 and den >= 0 (den.lo == 0 gives an infinite upper end)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        lo = np.where(den.hi > 0, num.lo / den.hi, 0.0)
        hi = np.where(den.lo > 0, num.hi / den.lo, np.inf)
    return IntervalArray(np.maximum(0.0, down(lo)), up(hi))


def in_room_boxes(px: IntervalArray, py: IntervalArray, room: RoomMap,
                  compiled: bool = kernels.AVAILABLE) -> np.ndarray:  # fmt: skip
    """Eq. (20): for point boxes [m] (arrays (M,)), 1 if [m] meets no segment and its centre is in
    the interior, 0 if it meets none and its centre is outside, [0, 1] otherwise.

    A segment can meet [m] only if their bounding boxes overlap and the segment's line meets [m]
    (the outward-rounded side of the line changes sign over [m]); only those pairs are computed.
    ``compiled``: run ``kernels.in_room`` (the same values, faster).
    """
    if compiled:
        shape = px.shape
        ends = [_kernel_array(e, shape) for e in (px.lo, px.hi, py.lo, py.hi)]
        return kernels.in_room(*ends, *room.kernel_segments[:4])
    xmin, xmax = np.minimum(room.ax, room.bx), np.maximum(room.ax, room.bx)
    ymin, ymax = np.minimum(room.ay, room.by), np.maximum(room.ay, room.by)
    overlap = ((px.lo[:, None] <= xmax) & (px.hi[:, None] >= xmin)
               & (py.lo[:, None] <= ymax) & (py.hi[:, None] >= ymin))  # fmt: skip
    box, seg = np.nonzero(overlap)
    meets_any = np.zeros(len(px.lo), dtype=bool)
    if len(box):
        abx = IntervalArray.point(room.bx[seg]) - room.ax[seg]
        aby = IntervalArray.point(room.by[seg]) - room.ay[seg]
        side = abx * (py[box] - room.ay[seg]) - aby * (px[box] - room.ax[seg])
        meets_any[box[(side.lo <= 0) & (side.hi >= 0)]] = True
    inside, decided = winding_inside(0.5 * (px.lo + px.hi), 0.5 * (py.lo + py.hi), room)
    undecided = meets_any | ~decided
    return np.where(undecided, b.UNKNOWN, np.where(inside, b.TRUE, b.FALSE)).astype(np.uint8)


def winding_inside(cx: np.ndarray, cy: np.ndarray, room: RoomMap) -> tuple[np.ndarray, np.ndarray]:
    """Winding number (eq. 11-12, as signed crossings of the ray y = cy to the right) == 1.

    Returns (inside, decided): a crossing whose side sign the outward-rounded determinant cannot
    decide makes the point undecided (never happens for centres of boxes that meet no segment,
    except within rounding of a segment's line).
    """
    cx, cy = np.asarray(cx, dtype=float), np.asarray(cy, dtype=float)
    upward = (room.ay[None, :] <= cy[:, None]) & (room.by[None, :] > cy[:, None])
    downward = (room.by[None, :] <= cy[:, None]) & (room.ay[None, :] > cy[:, None])
    point, seg = np.nonzero(upward | downward)
    abx = IntervalArray.point(room.bx[seg]) - room.ax[seg]
    aby = IntervalArray.point(room.by[seg]) - room.ay[seg]
    side = abx * (IntervalArray.point(cy[point]) - room.ay[seg]) - aby * (IntervalArray.point(cx[point]) - room.ax[seg])
    left, right = side.lo > 0, side.hi < 0
    up = upward[point, seg]
    votes = np.where(up & left, 1, 0) - np.where(~up & right, 1, 0)
    winding = np.bincount(point, weights=votes, minlength=len(cx))
    undecided = np.bincount(point, weights=~left & ~right, minlength=len(cx)) > 0
    return winding == 1, ~undecided


# ---------------------------------------------------------------- the tests as leaves


@dataclass(frozen=True)
class RangeData:
    """Measured distances d_i with relative accuracy alpha_i: [d_i] = [d_i (1 - a), d_i (1 + a)]."""

    distance_m: np.ndarray
    relative_accuracy: np.ndarray

    def __post_init__(self) -> None:
        d, a = np.asarray(self.distance_m, dtype=float), np.asarray(self.relative_accuracy, dtype=float)
        if d.shape != a.shape:
            raise ValueError(f"RangeData: {d.shape[0]} distances but {a.shape[0]} accuracies")
        bad = np.flatnonzero(~(np.isfinite(d) & (d >= 0)))
        if len(bad):
            raise ValueError(f"RangeData: distance_m[{bad[0]}] must be a finite distance >= 0, got {d[bad[0]]}")
        bad = np.flatnonzero(~((a >= 0) & (a < 1)))
        if len(bad):
            raise ValueError(f"RangeData: relative_accuracy[{bad[0]}] must be in [0, 1), got {a[bad[0]]}")

    @property
    def lower(self) -> np.ndarray:
        return down(self.distance_m * (1.0 - self.relative_accuracy))

    @property
    def upper(self) -> np.ndarray:
        return up(self.distance_m * (1.0 + self.relative_accuracy))


class DataAssociation(Leaf):
    """dat_i for every sensor i (eq. 17): r_i([p]) inside [d_i] -> 1, disjoint -> 0."""

    def __init__(self, room: RoomMap, ring: SensorRing, ranges: RangeData, name: str = "dat") -> None:
        super().__init__(ring.size, name)
        self.room, self.ring = room, ring
        self.lower, self.upper = ranges.lower, ranges.upper
        self.radius, self.angle = _polar(ring.x, ring.y)

    def evaluate(self, lo: np.ndarray, hi: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        sx, sy = _offset_points(lo, hi, rows, self.radius[cols], self.angle[cols])
        heading = IntervalArray(lo[rows, THETA], hi[rows, THETA]) + self.ring.heading[cols]
        d_lo, d_hi = self.lower[cols], self.upper[cols]
        r = remoteness_boxes(sx, sy, heading, self.ring.half_aperture[cols], self.room, within=d_hi, floor=d_lo)
        return b.from_bounds((r.lo >= d_lo) & (r.hi <= d_hi), (r.hi >= d_lo) & (r.lo <= d_hi))


class InRoom(Leaf):
    """in_room([p]) (eq. 20) on the x-y projection of the configuration box."""

    def __init__(self, room: RoomMap, name: str = "in_room") -> None:
        super().__init__(1, name)
        self.room = room

    def evaluate(self, lo: np.ndarray, hi: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        return in_room_boxes(IntervalArray(lo[rows, X], hi[rows, X]), IntervalArray(lo[rows, Y], hi[rows, Y]),
                             self.room)  # fmt: skip


class LegIn(Leaf):
    """leg_in_i (Sec. 3.3): NOT in_room(s_i) OR in_room(c_i), c_i at d_i's lower bound along the axis (eq. 13).

    Proposition 1: leg_in_i = 0 implies dat_i = 0, so it may strengthen dat_i by Theorem 1.
    """

    def __init__(self, room: RoomMap, ring: SensorRing, ranges: RangeData, name: str = "leg_in") -> None:
        super().__init__(ring.size, name)
        self.room = room
        self.radius, self.angle = _polar(ring.x, ring.y)
        # c_i in the robot frame; its polar form is rounded, so c_i is moved towards s_i by a margin
        # that covers the rounding (a nearer c_i keeps Prop. 1 true: [s_i, c_i] only shrinks).
        lower = np.maximum(ranges.lower * (1.0 - 1e-12) - 1e-12, 0.0)
        cx = ring.x + np.cos(ring.heading) * lower
        cy = ring.y + np.sin(ring.heading) * lower
        self.tip_radius, self.tip_angle = _polar(cx, cy)

    def evaluate(self, lo: np.ndarray, hi: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        sx, sy = _offset_points(lo, hi, rows, self.radius[cols], self.angle[cols])
        tx, ty = _offset_points(lo, hi, rows, self.tip_radius[cols], self.tip_angle[cols])
        return b.logical_or(b.logical_not(in_room_boxes(sx, sy, self.room)), in_room_boxes(tx, ty, self.room))

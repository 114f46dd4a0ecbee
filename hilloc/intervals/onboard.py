"""Onboard-lidar localization in a known room (Kieffer et al. 2000's method with a scanning lidar).

A lidar on the robot gives ranges r_k at measured bearings b_k (robot frame, CCW). Each beam's
true direction lies in b_k +- e_a and its true range, the distance along that direction to the
first wall, in r_k +- e_r. Two necessary conditions per beam make sound inclusion tests:

- ``BeamReach``: the nearest map point in the beam's cone (the remoteness of eq. 10 with
  half-aperture e_a) is at most r_k + e_r, since the hit point is in the cone;
- ``BeamFree``: Prop. 1 with the beam's whole direction interval: if the lidar is in the room and
  every point at distance r_k - e_r along a possible direction is outside, the beam hit a wall
  before r_k - e_r: impossible.

Neither is ever surely true, so the paver gives an outer approximation only. People and chair
legs are outliers: the q-relaxed AND over beams tolerates up to q of them (eq. 22).
The room map is a TOML file (``load_room_map``).
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from hilloc.intervals import boolean as b
from hilloc.intervals.boxes import TWO_PI, IntervalArray, down, up
from hilloc.intervals.inclusion import InclusionTest, Leaf, qrelaxed
from hilloc.intervals.paver import Paving, pave
from hilloc.intervals.room import THETA, InRoom, RoomMap, _offset_points, in_room_boxes, remoteness_boxes

_MAP_KEYS = {"name", "walls", "obstacles"}


class MapError(ValueError):
    """A room map that cannot be used; the message names the file and the field."""


@dataclass(frozen=True)
class RoomFile:
    name: str
    walls: list[tuple[float, float]]
    obstacles: list[list[tuple[float, float]]]
    room: RoomMap


def load_room_map(text: str, source: str) -> RoomFile:
    """Parse a map: ``[map] name, walls = [[x, y], ...] (CCW), obstacles = [[[x, y], ...], ...] (CW)``."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise MapError(f"{source}: not valid TOML: {e}") from None
    unknown = set(data) - {"map"}
    if unknown:
        raise MapError(f"{source}: unknown table {sorted(unknown)[0]!r}; expected [map]")
    if "map" not in data:
        raise MapError(f"{source}: [map]: missing")
    m = data["map"]
    unknown = set(m) - _MAP_KEYS
    if unknown:
        raise MapError(f"{source}: map.{sorted(unknown)[0]}: unknown key; expected one of {sorted(_MAP_KEYS)}")
    walls = _loop(m.get("walls"), f"{source}: map.walls")
    _check_simple(walls, f"{source}: map.walls")
    if _signed_area(walls) <= 0:
        raise MapError(f"{source}: map.walls: expected a counter-clockwise polygon, got a clockwise one")
    obstacles = []
    for k, loop in enumerate(m.get("obstacles", [])):
        pts = _loop(loop, f"{source}: map.obstacles[{k}]")
        _check_simple(pts, f"{source}: map.obstacles[{k}]")
        if _signed_area(pts) >= 0:
            raise MapError(f"{source}: map.obstacles[{k}]: expected a clockwise polygon (faces outward)")
        obstacles.append(pts)
    return RoomFile(str(m.get("name", source)), walls, obstacles, RoomMap.from_loops([walls, *obstacles]))


def _loop(value, where: str) -> list[tuple[float, float]]:
    if not isinstance(value, list) or len(value) < 3:
        raise MapError(f"{where}: expected a list of at least 3 [x_m, y_m] points, got {value!r}")
    pts = []
    for i, p in enumerate(value):
        if not (isinstance(p, list) and len(p) == 2 and all(isinstance(v, int | float) for v in p)):
            raise MapError(f"{where}[{i}]: expected [x_m, y_m], got {p!r}")
        if not all(math.isfinite(v) for v in p):
            raise MapError(f"{where}[{i}]: expected finite coordinates, got {p!r}")
        pts.append((float(p[0]), float(p[1])))
    return pts


def _check_simple(pts: list[tuple[float, float]], where: str) -> None:
    """A loop must not cross or touch itself (decided in rationals): in a loop that does, the winding
    number of eq. (11)-(12) is -1 or 2 in parts of the drawn room, which in_room then calls outside."""
    q = [(Fraction(x), Fraction(y)) for x, y in pts]
    n = len(q)
    for i in range(n):
        a, b_ = q[i], q[(i + 1) % n]
        c = q[(i + 2) % n]
        if _orient(a, b_, c) == 0 and (b_[0] - a[0]) * (c[0] - b_[0]) + (b_[1] - a[1]) * (c[1] - b_[1]) < 0:
            raise MapError(f"{where}: edges {i} and {(i + 1) % n} fold back on each other")
        for j in range(i + 2, n):
            if (j + 1) % n == i:
                continue  # adjacent: they share vertex i
            if _segments_meet(a, b_, q[j], q[(j + 1) % n]):
                raise MapError(f"{where}: edges {i} and {j} cross (a map loop must be simple)")


def _orient(a, b_, c) -> Fraction:
    return (b_[0] - a[0]) * (c[1] - a[1]) - (b_[1] - a[1]) * (c[0] - a[0])


def _segments_meet(p, q, r, s) -> bool:
    """Whether the closed segments [p, q] and [r, s] have a point in common (exact)."""
    o1, o2, o3, o4 = _orient(p, q, r), _orient(p, q, s), _orient(r, s, p), _orient(r, s, q)
    if o1 * o2 < 0 and o3 * o4 < 0:
        return True

    def on(a, b_, c) -> bool:  # c on [a, b] given orient(a, b, c) == 0
        return min(a[0], b_[0]) <= c[0] <= max(a[0], b_[0]) and min(a[1], b_[1]) <= c[1] <= max(a[1], b_[1])

    return ((o1 == 0 and on(p, q, r)) or (o2 == 0 and on(p, q, s)) or (o3 == 0 and on(r, s, p))
            or (o4 == 0 and on(r, s, q)))  # fmt: skip


def _signed_area(pts: list[tuple[float, float]]) -> float:
    return 0.5 * sum(a[0] * c[1] - c[0] * a[1] for a, c in zip(pts, pts[1:] + pts[:1], strict=True))


@dataclass(frozen=True)
class Beams:
    """Beams of one scan, in the robot frame: bearings (CCW rad) and ranges (m), with their bounds."""

    bearing_rad: np.ndarray
    range_m: np.ndarray
    bearing_bound_rad: float
    range_bound_m: float

    @property
    def lower(self) -> np.ndarray:
        return np.maximum(0.0, down(self.range_m - self.range_bound_m))

    @property
    def upper(self) -> np.ndarray:
        return up(self.range_m + self.range_bound_m)


def pick_beams(angles_rad: np.ndarray, ranges_m: np.ndarray, count: int, bearing_bound_rad: float,
               range_bound_m: float) -> Beams:  # fmt: skip
    """``count`` beams spread over the scan: for each of ``count`` even directions the sample nearest to it."""
    angles = np.asarray(angles_rad, dtype=float)
    ranges = np.asarray(ranges_m, dtype=float)
    valid = np.isfinite(ranges) & (ranges > range_bound_m)
    angles, ranges = angles[valid], ranges[valid]
    if len(angles) == 0:
        raise ValueError("the scan has no valid sample")
    wanted = np.arange(count) * (TWO_PI / count)
    gap = np.abs(np.remainder(angles[None, :] - wanted[:, None] + math.pi, TWO_PI) - math.pi)
    picked = np.unique(np.argmin(gap, axis=1))
    return Beams(angles[picked], ranges[picked], bearing_bound_rad, range_bound_m)


class BeamReach(Leaf):
    """Per beam: the cone's remoteness (eq. 10, half-aperture e_a) <= r + e_r (else 0)."""

    def __init__(self, room: RoomMap, beams: Beams) -> None:
        super().__init__(len(beams.range_m), "beam_reach")
        self.room, self.beams = room, beams
        self.upper = beams.upper

    def evaluate(self, lo, hi, rows, cols):
        zero = np.zeros(len(rows))
        sx, sy = _offset_points(lo, hi, rows, zero, zero)
        heading = IntervalArray(lo[rows, THETA], hi[rows, THETA]) + self.beams.bearing_rad[cols]
        aperture = np.full(len(rows), self.beams.bearing_bound_rad)
        r = remoteness_boxes(sx, sy, heading, aperture, self.room, within=self.upper[cols])
        return b.from_bounds(np.zeros(len(rows), dtype=bool), r.lo <= self.upper[cols])


class BeamFree(Leaf):
    """Per beam: NOT in_room(lidar) OR in_room(points at r - e_r along b +- e_a) (Prop. 1)."""

    def __init__(self, room: RoomMap, beams: Beams) -> None:
        super().__init__(len(beams.range_m), "beam_free")
        self.room, self.beams = room, beams
        # Nearer than r - e_r by a margin covering rounding: a nearer point keeps Prop. 1 true.
        self.reach = np.maximum(beams.lower * (1.0 - 1e-12) - 1e-12, 0.0)

    def evaluate(self, lo, hi, rows, cols):
        zero = np.zeros(len(rows))
        sx, sy = _offset_points(lo, hi, rows, zero, zero)
        spread = self.beams.bearing_bound_rad
        th = IntervalArray(lo[rows, THETA] - spread, hi[rows, THETA] + spread) + self.beams.bearing_rad[cols]
        reach = self.reach[cols]
        tx = IntervalArray(lo[rows, 0], hi[rows, 0]) + th.cos().scale(reach)
        ty = IntervalArray(lo[rows, 1], hi[rows, 1]) + th.sin().scale(reach)
        return b.logical_or(b.logical_not(in_room_boxes(sx, sy, self.room)), in_room_boxes(tx, ty, self.room))


class Clearance(Leaf):
    """The robot (a disk of ``radius_m`` about its centre) does not overlap a wall: 0 where every point
    of the box is nearer than the radius to one segment.

    The lidar sits at the centre, so without this, boxes straddling a wall are never rejected: the
    beams' tests are all undecided there. Distance from the box centre to the segment plus the box's
    half-diagonal bounds every point's distance; a relative 1e-9 margin covers rounding.
    """

    def __init__(self, room: RoomMap, radius_m: float) -> None:
        super().__init__(1, "clearance")
        self.room, self.radius = room, float(radius_m)

    def evaluate(self, lo, hi, rows, cols):
        cx, cy = 0.5 * (lo[rows, 0] + hi[rows, 0]), 0.5 * (lo[rows, 1] + hi[rows, 1])
        half_diag = 0.5 * np.hypot(hi[rows, 0] - lo[rows, 0], hi[rows, 1] - lo[rows, 1])
        r = self.room
        ex, ey = (r.bx - r.ax)[None, :], (r.by - r.ay)[None, :]
        t = ((cx[:, None] - r.ax) * ex + (cy[:, None] - r.ay) * ey) / (ex * ex + ey * ey)
        t = np.clip(t, 0.0, 1.0)
        dist = np.hypot(cx[:, None] - (r.ax + t * ex), cy[:, None] - (r.ay + t * ey))
        farthest = (dist + half_diag[:, None]) * (1 + 1e-9) + 1e-9
        touching = np.any(farthest < self.radius, axis=1)
        return np.where(touching, b.FALSE, b.UNKNOWN).astype(np.uint8)


def onboard_test(room: RoomMap, beams: Beams, q: int, robot_radius_m: float = 0.0) -> InclusionTest:
    """in_room & clearance & q-relaxed AND over beams of (BeamFree & BeamReach) (eq. 22 with the beam tests)."""
    beams_test = qrelaxed(BeamFree(room, beams) & BeamReach(room, beams), q)
    if robot_radius_m > 0:
        return InRoom(room) & Clearance(room, robot_radius_m) & beams_test
    return InRoom(room) & beams_test


def locate(room: RoomMap, beams: Beams, q: int, eps: float = 0.05, robot_radius_m: float = 0.0) -> Paving:
    """The outer approximation of every pose in the room consistent with all but q beams."""
    lo = np.array([room.ax.min(), room.ay.min(), 0.0])
    hi = np.array([room.ax.max(), room.ay.max(), math.nextafter(TWO_PI, math.inf)])
    return pave(lo, hi, onboard_test(room, beams, q, robot_radius_m), eps, bisect_scale=np.array([1.0, 1.0, 2.0]))

"""Counterexamples from the eighth adversarial review: the interval/SIVIA core (main at 906e4cc).

Each test is one concrete, deterministic input and fails on the code under review. Decisions are
exact: ``fractions.Fraction`` on the float inputs; no float tolerance is used near a decision.
"""

import math
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest

from hilloc.intervals import boolean as b
from hilloc.intervals import kernels
from hilloc.intervals.boxes import IntervalArray
from hilloc.intervals.inclusion import all_of, strengthen
from hilloc.intervals.paver import pave
from hilloc.intervals.room import (
    DataAssociation,
    InRoom,
    LegIn,
    RangeData,
    RoomMap,
    SensorRing,
    point_remoteness,
    remoteness_boxes,
)

# ----- the cone's apex on a segment: eq. (5) gives 0, Table A.1/B.1's tests (6)-(8) miss it ------
# A 4 m square room; one sonar 0.5 m to the robot's left (robot frame (0, 0.5)), pointing to the
# robot's right (heading -pi/2), half-aperture 0.2 rad. At the configuration (2, 3.5, 0) the sonar
# sits at (2, 4) exactly, on the top wall (4, 4) -> (0, 4), its cone pointing down into the room.
# Eq. (5): s is on the reflecting side (det = 0, eq. 2) and s itself is a point of [a, b] inside
# the cone (eq. 4 holds for m = s: both determinants are 0), so the remoteness is 0. Table A.1
# takes the minimum over h, a, b, h1, h2 only: h = s has no direction for test (6), and test (8)
# assumes s strictly on the left (sa and sb are then less than a half-turn apart); here both edges
# point into the room, so every candidate of the top wall fails and the bottom wall's 4 m wins.
SQUARE = RoomMap.from_loops([[(0.0, 0.0), (4.0, 0.0), (4.0, 4.0), (0.0, 4.0)]])
LEFT_SONAR = SensorRing(np.array([0.0]), np.array([0.5]), np.array([-math.pi / 2]), np.array([0.2]))
ON_THE_WALL = np.array([2.0, 3.5, 0.0])


def sonar_on_a_segment(pose) -> bool:
    """Exactly: at heading 0 the sonar is at (x + x~, y + y~); is that a point of a map segment?"""
    assert pose[2] == 0.0  # cos 0 = 1 and sin 0 = 0 exactly, so the sonar's position is rational
    sx = Fraction(float(pose[0])) + Fraction(float(LEFT_SONAR.x[0]))
    sy = Fraction(float(pose[1])) + Fraction(float(LEFT_SONAR.y[0]))
    for ax, ay, bx, by in zip(SQUARE.ax, SQUARE.ay, SQUARE.bx, SQUARE.by, strict=True):
        ax, ay, bx, by = (Fraction(float(v)) for v in (ax, ay, bx, by))
        on_line = (bx - ax) * (sy - ay) - (by - ay) * (sx - ax) == 0
        if on_line and min(ax, bx) <= sx <= max(ax, bx) and min(ay, by) <= sy <= max(ay, by):
            return True
    return False


@pytest.mark.parametrize("compiled", [False, True] if kernels.AVAILABLE else [False])
def test_remoteness_of_a_cone_whose_apex_lies_on_a_wall_contains_zero(compiled):
    """Input: the sensor box {(2, 4)} x heading {-pi/2} (the point configuration above), half-aperture
    0.2, the square room. Expected: an interval holding 0, eq. (5)'s remoteness (the apex (2, 4) is
    a point of the top wall, decided in rationals). Seen: [3.99999999999999, 4.00000000000001] (the
    bottom wall), in the numpy reference and the kernel alike, and point_remoteness says 4.
    Fixed: Table B.1 flags a cone whose apex may lie on a segment, and the interval is lowered
    to 0 there (point_remoteness takes the apex as a candidate at 0)."""
    assert sonar_on_a_segment(ON_THE_WALL)
    point = IntervalArray.point(np.array([2.0])), IntervalArray.point(np.array([4.0]))
    heading = IntervalArray.point(np.array([-math.pi / 2]))
    r = remoteness_boxes(*point, heading, np.array([0.2]), SQUARE, within=np.array([10.0]), compiled=compiled)
    assert r.lo[0] <= 0.0 <= r.hi[0], (r.lo[0], r.hi[0])
    u1 = (math.cos(-math.pi / 2 - 0.2), math.sin(-math.pi / 2 - 0.2))
    u2 = (math.cos(-math.pi / 2 + 0.2), math.sin(-math.pi / 2 + 0.2))
    assert point_remoteness(2.0, 4.0, u1, u2, SQUARE) == 0.0


def test_an_inner_box_of_dat_holds_no_configuration_with_the_apex_on_a_wall():
    """Input: [d] = 4 m +- 2 % for the sonar, the box [1.9, 2.1] x [3.499, 3.5] x [0, 0.001]. It holds
    (2, 3.5, 0), whose remoteness is 0 (apex on the top wall, decided in rationals), not in
    [3.92, 4.08]. Expected: dat not 1 on the box. Seen: dat = 1 (the box would be stored inner).
    Fixed: with [d]'s lower end above 0 (so r = 0 fails [d]), a box where the apex may be on a
    segment gets an upper end of +inf (dat is then never 1 there, and its 0 stays exact)."""
    ranges = RangeData(np.array([4.0]), np.array([0.02]))
    lo, hi = np.array([[1.9, 3.499, 0.0]]), np.array([[2.1, 3.5, 0.001]])
    assert np.all((lo[0] <= ON_THE_WALL) & (hi[0] >= ON_THE_WALL)) and sonar_on_a_segment(ON_THE_WALL)
    assert not Fraction(float(ranges.lower[0])) <= 0  # r = 0 is outside [d]: the point is inconsistent
    assert DataAssociation(SQUARE, LEFT_SONAR, ranges)(lo, hi)[0, 0] != b.TRUE


def test_sivia_keeps_a_configuration_whose_sonar_touches_a_wall():
    """Input: d = 0 (so [d] = [0, 0]), the test in_room & all_of(strengthen(dat, leg_in)) over
    [0, 4]^2 x [0, 2 pi], eps = 0.05. The truth (2, 3.5, 0) is in the room (in_room: its centre is
    0.5 m from every wall) and its one range is exact (r = 0, apex on the top wall, decided in
    rationals). Expected: a nonempty outer set holds the truth. Seen: 4484 outer boxes (the
    configurations whose cone straddles a wall's line at its apex), none holding the truth."""
    assert sonar_on_a_segment(ON_THE_WALL)
    ranges = RangeData(np.array([0.0]), np.array([0.02]))
    test = InRoom(SQUARE) & all_of(strengthen(DataAssociation(SQUARE, LEFT_SONAR, ranges),
                                              LegIn(SQUARE, LEFT_SONAR, ranges)))  # fmt: skip
    paving = pave(np.array([0.0, 0.0, 0.0]), np.array([4.0, 4.0, math.nextafter(2 * math.pi, 7.0)]), test, 0.05)
    assert not paving.is_empty
    assert paving.contains(ON_THE_WALL)


@pytest.mark.skipif(not kernels.AVAILABLE, reason="numba is not installed")
def test_the_kernel_takes_the_apex_as_the_reference_does():
    """The fix's floor rule (room._apex_at_zero) in kernels.remoteness_within: on sensor boxes on,
    across and near the walls (widths 0 to 0.1 m, every heading) with floors below, at and above 0,
    the kernel returns the reference's floats, bit for bit, and both kinds of apex answer occur."""
    rng = np.random.default_rng(8)
    n = 4000
    j = rng.integers(0, SQUARE.size, n)
    t = rng.choice([0.0, 0.5, 1.0, 0.25], n)
    sx = SQUARE.ax[j] + t * (SQUARE.bx[j] - SQUARE.ax[j])
    sy = SQUARE.ay[j] + t * (SQUARE.by[j] - SQUARE.ay[j])
    w = rng.choice([0.0, 1e-12, 1e-3, 0.1], (n, 2)) * rng.uniform(0, 1, (n, 2))
    box_x, box_y = IntervalArray(sx - w[:, 0], sx + w[:, 0]), IntervalArray(sy - w[:, 1], sy + w[:, 1])
    h = rng.uniform(0, 2 * math.pi, n)
    heading = IntervalArray(h, h + rng.choice([0.0, 1e-9, 0.3], n))
    floor = rng.choice([-1e-300, 0.0, 0.5, 3.9, 10.0], n)
    within = np.full(n, 12.0)
    args = (box_x, box_y, heading, np.full(n, 0.2), SQUARE)
    got = remoteness_boxes(*args, within=within, floor=floor, compiled=True)
    want = remoteness_boxes(*args, within=within, floor=floor, compiled=False)
    assert np.array_equal(got.lo, want.lo) and np.array_equal(got.hi, want.hi)
    assert np.count_nonzero(want.lo == 0.0) > 100 and np.count_nonzero(np.isinf(want.hi) & (floor > 0)) > 100


MAP_TEXT = (Path(__file__).resolve().parents[1] / "hardware" / "lab-room.toml").read_text()


# ----- a map loop that crosses itself: part of the drawn room is "outside" for in_room (eq. 11-12) -------
def test_a_walls_loop_that_crosses_itself_is_refused():
    """Input: walls [[0, 0], [6, 0], [0, 4], [2, 4]] (counter-clockwise by signed area, 8 m^2, so
    accepted), whose edges 1 and 3 cross at (1.5, 3) (decided in rationals below). The winding
    number is -1 in the lobe (1.5, 3), (0, 4), (2, 4), so in_room says 0 for a robot standing there,
    e.g. at (1, 3.5), and every pose of it is discarded. Expected: a MapError naming the file,
    map.walls and the two edges. Seen: the map loads. Fixed: load_room_map refuses a loop whose
    edges meet other than at their shared vertex (exact, in rationals)."""
    from hilloc.intervals.onboard import MapError, load_room_map

    p = [(Fraction(x), Fraction(y)) for x, y in ((0, 0), (6, 0), (0, 4), (2, 4))]
    t = Fraction(3, 4)  # edge 1 at t and edge 3 at 1/4 meet at (3/2, 3)
    assert p[1][0] + t * (p[2][0] - p[1][0]) == Fraction(3, 2) == p[3][0] + (p[0][0] - p[3][0]) / 4
    assert p[1][1] + t * (p[2][1] - p[1][1]) == 3 == p[3][1] + (p[0][1] - p[3][1]) / 4
    with pytest.raises(MapError, match=r"room.toml: map.walls: edges 1 and 3 cross"):
        load_room_map("[map]\nwalls = [[0, 0], [6, 0], [0, 4], [2, 4]]\n", "room.toml")
    with pytest.raises(MapError, match=r"room.toml: map.obstacles\[0\]: edges 0 and 1 fold back"):
        load_room_map("[map]\nwalls = [[0, 0], [6, 0], [6, 4], [0, 4]]\n"
                      "obstacles = [[[1, 1], [1, 2], [1, 1.5], [2, 1]]]\n", "room.toml")  # fmt: skip
    with pytest.raises(MapError, match=r"room.toml: map.walls: edges 0 and 2 cross"):  # vertex 3 on edge 0
        load_room_map("[map]\nwalls = [[0, 0], [4, 0], [4, 4], [2, 0], [0, 4]]\n", "room.toml")
    assert load_room_map(MAP_TEXT, "lab-room.toml").room.size == 8  # the lab's map is simple


# ----- direction_range of a flat box across the seam's far side: the opposite half-plane -------------
def test_the_direction_range_of_a_flat_box_holds_every_direction_of_it():
    """Input: the box [-4, 1] x [-1e-16, -1e-17] (it holds no origin: y < 0), whose point (0, -5e-17)
    has direction -pi/2 exactly (x = 0, y < 0). Its directions are those of the lower half-plane
    near -pi and 0; measured from the centre's direction (-pi, rounded to -pi_f), the corner (1, -1e-17)
    is at pi_f - 1e-17 and pi_f + that rounds to 2 pi_f, which remainder() wraps to 0: the corner is
    put at -pi. Expected: a range holding -pi/2 (mod 2 pi). Seen: [-2 pi - 1e-12, -pi + 1e-12], the
    upper half-plane. (The landmark contractor narrows x before it asks, and global_init's boxes are
    wider than 1e-9, so neither meets a box this flat; the helper's contract is what fails.)
    Fixed: no reference direction; a box meeting the negative x-axis takes the directions of -v plus
    pi (continuous there), decided by exact comparisons."""
    from hilloc.intervals.landmarks import direction_range

    lo, hi, known = direction_range(IntervalArray(np.array([-4.0]), np.array([1.0])),
                                    IntervalArray(np.array([-1e-16]), np.array([-1e-17])))  # fmt: skip
    assert known[0]
    # -pi/2 + 2 pi k = c pi with c = 2k - 1/2, pi strictly between two adjacent floats: decided exactly
    pi_lo, pi_hi = Fraction(math.pi), Fraction(math.nextafter(math.pi, 4.0))
    lo_q, hi_q = Fraction(float(lo[0])), Fraction(float(hi[0]))
    coefficients = [Fraction(4 * k - 1, 2) for k in range(-2, 3)]
    assert any(lo_q <= min(c * pi_lo, c * pi_hi) and max(c * pi_lo, c * pi_hi) <= hi_q for c in coefficients)


# ----- the regression sweep: cones on, along and at the ends of walls, against eq. (5) itself ---------
def eq5_remoteness(sx, sy, heading, gamma, room):
    """Eq. (5) and (10) in mpmath, independently of Table A.1: for each segment with s on its
    reflecting side, the nearest point of [a, b] clipped to the cone's two half-planes (eq. 4)."""
    import mpmath

    u1 = (mpmath.cos(heading - gamma), mpmath.sin(heading - gamma))
    u2 = (mpmath.cos(heading + gamma), mpmath.sin(heading + gamma))
    best = mpmath.inf
    for ax, ay, bx, by in zip(room.ax, room.ay, room.bx, room.by, strict=True):
        ax, ay, bx, by = (mpmath.mpf(float(v)) for v in (ax, ay, bx, by))
        abx, aby = bx - ax, by - ay
        if abx * (sy - ay) - aby * (sx - ax) < 0:
            continue
        t0, t1 = mpmath.mpf(0), mpmath.mpf(1)
        feasible = True
        for sign, u in ((1, u1), (-1, u2)):  # sign * det(u, a + t ab - s) >= 0
            c0, c1 = sign * (u[0] * (ay - sy) - u[1] * (ax - sx)), sign * (u[0] * aby - u[1] * abx)
            if c1 > 0:
                t0 = max(t0, -c0 / c1)
            elif c1 < 0:
                t1 = min(t1, -c0 / c1)
            elif c0 < 0:
                feasible = False
        if not feasible or t0 > t1:
            continue
        t = min(max(((sx - ax) * abx + (sy - ay) * aby) / (abx * abx + aby * aby), t0), t1)
        best = min(best, mpmath.hypot(ax + t * abx - sx, ay + t * aby - sy))
    return best


@pytest.mark.parametrize("room_name", ["square", "inexact"])
def test_the_remoteness_interval_holds_eq_5_on_cones_at_the_walls(room_name):
    """40 cones per room with their apex on a wall, at a vertex, or 1e-15 / 1e-300 m from one, edges
    along a wall or through a vertex, headings near 0, pi and 2 pi k, boxes of widths 0 to 0.05:
    at every corner of each box, eq. (5)'s remoteness (400 digits, as an apex 1e-300 m off a wall
    needs: the cone's clip of [a, b] is decided by terms 1e-300 times the others; a relative margin of
    1e-50 around the interval's ends would be 'undecided' and fail) lies in the interval, numpy and kernel,
    with and without the far-segment cut (whose interval then lies above ``within``)."""
    import itertools

    import mpmath

    room = SQUARE if room_name == "square" else RoomMap.from_loops(
        [[(-3.1, -2.7), (2.9, -2.3), (3.3, 1.9), (-2.7, 2.1)], [(0.1, 0.3), (0.1, 0.7), (0.7, 0.7), (0.7, 0.3)]])
    rng = np.random.default_rng(88)
    cones = []
    for _ in range(40):
        j = rng.integers(room.size)
        ax, ay, bx, by = room.ax[j], room.ay[j], room.bx[j], room.by[j]
        t = rng.choice([0.0, 1.0, 0.5, rng.uniform()])
        length = math.hypot(bx - ax, by - ay)
        off = rng.choice([0.0, 0.0, 1e-300, -1e-300, 1e-15, -1e-15, 0.3]) / length
        sx, sy = ax + t * (bx - ax) - (by - ay) * off, ay + t * (by - ay) + (bx - ax) * off
        along = math.atan2(by - ay, bx - ax)
        k = rng.integers(room.size)
        vertex = math.atan2(room.ay[k] - sy, room.ax[k] - sx)
        base = rng.choice([along + 0.2, along - 0.2, along + math.pi - 0.2, vertex + 0.2, vertex - 0.2,
                           along - math.pi / 2, rng.uniform(0, 2 * math.pi)]) + 2 * math.pi * rng.choice([0, 1, -1])
        hs, hh = rng.choice([0.0, 1e-12, 0.05]), rng.choice([0.0, 1e-12, 0.01])
        cones.append((sx - hs, sx + hs, sy - hs, sy + hs, base - hh, base + hh))
    c = np.array(cones)
    args = (IntervalArray(c[:, 0], c[:, 1]), IntervalArray(c[:, 2], c[:, 3]), IntervalArray(c[:, 4], c[:, 5]),
            np.full(len(c), 0.2), room)  # fmt: skip
    within = np.full(len(c), 1.0)
    results = [(remoteness_boxes(*args, within=w, compiled=k), w) for w in (None, within)
               for k in ([False, True] if kernels.AVAILABLE else [False])]  # fmt: skip
    apices = 0
    with mpmath.workdps(400):
        for i, cone in enumerate(cones):
            for sx, sy, h in itertools.product(cone[0:2], cone[2:4], cone[4:6]):
                r = eq5_remoteness(mpmath.mpf(sx), mpmath.mpf(sy), mpmath.mpf(h), mpmath.mpf(0.2), room)
                apices += r == 0
                margin = abs(r) * mpmath.mpf(10) ** -50 if mpmath.isfinite(r) else 0
                for res, w in results:
                    lo, hi = mpmath.mpf(float(res.lo[i])), mpmath.mpf(float(res.hi[i]))
                    if w is not None and r > w[i]:
                        assert r >= lo + margin or lo > w[i], (i, sx, sy, h)
                        continue
                    assert (lo + margin <= r or r == lo == 0) and (r <= hi - margin or hi == r == mpmath.inf), (
                        i, sx, sy, h, r, res.lo[i], res.hi[i])
    assert apices > 20  # the apex-on-a-wall case is among them

"""The test cases of Kieffer et al. 2000, Sec. 6, rebuilt (the paper publishes no coordinates).

Robot (Sec. 6): the Robuter's 24 sonars, half-aperture gamma = 0.2 rad and relative accuracy
alpha = 2 %. Fig. 1/8 show a belt around a rectangular body; we take a 1.0 m x 0.7 m body with one
sonar every 15 deg, pointing radially outward and placed where its axis from the body centre
leaves the rectangle (``ROBOT_HALF_LENGTH_M``, ``ROBOT_HALF_WIDTH_M``).

Room (Fig. 7 like, inside the search square [-12, 12]^2): an upper hall [-10, 10] x [-3, 10]
with one 1 m square pillar centred at (-5, 5), and below it, behind a 0.2 m partition pierced by
a 1 m door at x in [-0.5, 0.5], a bay [-7, 7] x [-10, -3.2] whose bottom wall has a 1 m x 0.2 m
recess opposite the door. The bay is symmetric under the half-turn about its centre (0, -6.6)
(the door's edges and the recess's look alike to a sonar: no cone from the bay sees through the
door), and a half-turn keeps each sonar's index, so a robot in the bay has a twin the data cannot
tell apart: the paper's case 2 "local symmetries". The hall is not symmetric (the pillar), so a
robot there is found once (case 1).

Measurements are the remoteness r_i of eq. (10) at the true configuration (as the paper built
Fig. 8), computed in 50-digit arithmetic and so exact to far below alpha; [d_i] = d_i [1 -+ alpha].
Case 3 measures in the true room of Fig. 13 (pillar moved to (-5, 6), a second pillar at
(3, 7): sonars 0, 6, 7 and 23 then see what the map cannot explain) with the ranges of sonars 12
and 17 doubled, 6 outliers in all as in the paper, and localizes with the map of cases 1-2 and without in_room.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from hilloc.intervals.inclusion import InclusionTest, all_of, qrelaxed, strengthen
from hilloc.intervals.paver import Paving, pave
from hilloc.intervals.room import DataAssociation, InRoom, LegIn, RangeData, RoomMap, SensorRing, point_ranges

SONARS = 24
HALF_APERTURE_RAD = 0.2
RELATIVE_ACCURACY = 0.02
ROBOT_HALF_LENGTH_M = 0.5
ROBOT_HALF_WIDTH_M = 0.35
EPS = 0.04
#: [-12, 12]^2 x [0, 2 pi]; the heading's upper end is rounded up so the domain holds all of [0, 2 pi].
DOMAIN_LO = np.array([-12.0, -12.0, 0.0])
DOMAIN_HI = np.array([12.0, 12.0, math.nextafter(2 * math.pi, math.inf)])
HEADING_PERIOD = {2: 2 * math.pi}
DOUBLED_SONARS = (12, 17)
#: Bisection weighs 1 rad of heading as 2 m (the cones' directions matter more than their apices):
#: measured 20 % faster and 40 % smaller sets on case 1 than plain widest-side bisection.
BISECT_SCALE = np.array([1.0, 1.0, 2.0])


def square(cx: float, cy: float, side: float = 1.0) -> list[tuple[float, float]]:
    """A square pillar, clockwise (its reflecting faces point outward)."""
    h = side / 2
    return [(cx - h, cy - h), (cx - h, cy + h), (cx + h, cy + h), (cx + h, cy - h)]


HALL_AND_BAY = [
    (-7.0, -10.0), (-0.5, -10.0), (-0.5, -10.2), (0.5, -10.2), (0.5, -10.0), (7.0, -10.0), (7.0, -3.2),
    (0.5, -3.2), (0.5, -3.0), (10.0, -3.0), (10.0, 10.0), (-10.0, 10.0), (-10.0, -3.0), (-0.5, -3.0),
    (-0.5, -3.2), (-7.0, -3.2),
]  # fmt: skip
PAPER_MAP = RoomMap.from_loops([HALL_AND_BAY, square(-5.0, 5.0)])
CASE3_ROOM = RoomMap.from_loops([HALL_AND_BAY, square(-5.0, 6.0), square(3.0, 7.0)])


def sonar_ring(n: int = SONARS, half_aperture: float = HALF_APERTURE_RAD) -> SensorRing:
    heading = np.arange(n) * (2 * math.pi / n)
    c, s = np.cos(heading), np.sin(heading)
    with np.errstate(divide="ignore"):
        reach = np.minimum(np.where(c != 0, ROBOT_HALF_LENGTH_M / np.abs(c), np.inf),
                           np.where(s != 0, ROBOT_HALF_WIDTH_M / np.abs(s), np.inf))  # fmt: skip
    return SensorRing(reach * c, reach * s, heading, np.full(n, half_aperture))


@dataclass(frozen=True)
class Problem:
    """One localization problem: the robot's map, ring, data and the truth it came from."""

    case: int
    room: RoomMap
    ring: SensorRing
    ranges: RangeData
    truth: np.ndarray
    use_in_room: bool
    outliers: int

    @cached_property
    def leaves(self) -> tuple[DataAssociation, LegIn, InRoom]:
        """The elementary tests, built once, so that every q's test has the same mask layout."""
        return (DataAssociation(self.room, self.ring, self.ranges), LegIn(self.room, self.ring, self.ranges),
                InRoom(self.room))  # fmt: skip

    def test(self, q: int = 0, in_room: bool | None = None, leg_in: bool = True) -> InclusionTest:
        """t_ideal (eq. 21) for q = 0, t_outliers (eq. 22) for q > 0; parts can be switched off (Table 4)."""
        dat_leaf, leg_leaf, room_leaf = self.leaves
        dat: InclusionTest = strengthen(dat_leaf, leg_leaf) if leg_in else dat_leaf
        combined = all_of(dat) if q == 0 else qrelaxed(dat, q)
        use_room = self.use_in_room if in_room is None else in_room
        return room_leaf & combined if use_room else combined

    def solve(self, q: int = 0, eps: float = EPS, masked: bool = True, in_room: bool | None = None,
              leg_in: bool = True) -> Paving:  # fmt: skip
        return pave(DOMAIN_LO, DOMAIN_HI, self.test(q, in_room, leg_in), eps, masked=masked,
                    bisect_scale=BISECT_SCALE)  # fmt: skip


def measure(room: RoomMap, ring: SensorRing, pose: np.ndarray) -> np.ndarray:
    """Exact remoteness of the map from every cone (50-digit arithmetic, rounded to float)."""
    import mpmath

    with mpmath.workdps(50):
        ranges = point_ranges(room, ring, [mpmath.mpf(float(v)) for v in pose], lib=mpmath)
        return np.array([float(r) for r in ranges])


def case(number: int) -> Problem:
    ring = sonar_ring()
    alpha = np.full(ring.size, RELATIVE_ACCURACY)
    if number == 1:
        truth = np.array([-2.0, 3.0, 9 * math.pi / 32])
        return Problem(1, PAPER_MAP, ring, RangeData(measure(PAPER_MAP, ring, truth), alpha), truth, True, 0)
    if number == 2:
        truth = np.array([1.0, -7.5, math.pi])
        return Problem(2, PAPER_MAP, ring, RangeData(measure(PAPER_MAP, ring, truth), alpha), truth, True, 0)
    if number == 3:
        truth = np.array([-2.0, 3.0, 9 * math.pi / 32])
        actual = measure(CASE3_ROOM, ring, truth)
        with_map = measure(PAPER_MAP, ring, truth)
        d = actual.copy()
        d[list(DOUBLED_SONARS)] *= 2.0
        data = RangeData(d, alpha)
        outliers = int(np.count_nonzero((with_map < data.lower) | (with_map > data.upper)))
        return Problem(3, PAPER_MAP, ring, data, truth, False, outliers)
    raise ValueError(f"case must be 1, 2 or 3, got {number}")


def omne(problem: Problem, eps: float = EPS, q_max: int | None = None, reuse: bool = True,
         stop_when_nonempty: bool = True) -> Iterator[tuple[int, Paving]]:  # fmt: skip
    """OMNE's policy (Sec. 4.3): q = 0, 1, ... until the set is nonempty (or q_max is reached).

    With ``reuse`` the q + 1 search starts from the leaves of the q search (``pave``'s seeds):
    the same outer set as a search from scratch (docs/sivia.md), without testing again what the
    q search decided.
    """
    q_max = problem.ring.size - 1 if q_max is None else q_max
    leaves = None
    for q in range(q_max + 1):
        paving = pave(DOMAIN_LO, DOMAIN_HI, problem.test(q), eps, bisect_scale=BISECT_SCALE, seeds=leaves,
                      keep_leaves=reuse and q < q_max)  # fmt: skip
        yield q, paving
        if stop_when_nonempty and not paving.is_empty:
            return
        leaves = paving.leaves

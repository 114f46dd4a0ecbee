"""Pose from known point landmarks seen in the robot frame: the problem hilloc and codac are timed on.

Landmark j at world position L_j is measured in the robot frame as a box [u_j] x [v_j]
(each coordinate to +-``BOUND_M``). The pose p = (x, y, theta) is consistent with it iff
R(theta)^T (L_j - c) lies in that box. ``LandmarkTest`` is the inclusion test of the 6 such
constraints (a family), ``LandmarkContractor`` their forward-backward contractor:
L_j - c = R(theta) (u, v) gives x and y directly (forward), and the direction of L_j - c minus the
direction of (u, v) gives theta (backward).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hilloc.intervals import boolean as b
from hilloc.intervals.boxes import TWO_PI, IntervalArray
from hilloc.intervals.contractors import Contractor, is_empty
from hilloc.intervals.inclusion import InclusionTest, Leaf, all_of, qrelaxed

BOUND_M = 0.05
LANDMARKS = np.array([[-8.0, 6.0], [7.0, 8.0], [9.0, -5.0], [-6.0, -9.0], [1.0, 10.0], [-10.0, -1.0]])
TRUTH = np.array([2.0, -1.5, 1.1])
DOMAIN_LO = np.array([-12.0, -12.0, 0.0])
DOMAIN_HI = np.array([12.0, 12.0, math.nextafter(TWO_PI, math.inf)])
#: Slack (rad) on angle ranges from atan2 and their sums, far above their few-ulp errors.
ANGLE_SLACK = 1e-12


@dataclass(frozen=True)
class LandmarkProblem:
    landmarks: np.ndarray  # (m, 2) world positions
    u_lo: np.ndarray
    u_hi: np.ndarray
    v_lo: np.ndarray
    v_hi: np.ndarray
    truth: np.ndarray
    outliers: int

    def test(self, q: int = 0) -> InclusionTest:
        family = LandmarkTest(self)
        return all_of(family) if q == 0 else qrelaxed(family, q)

    def contractor(self, q: int = 0, rounds: int = 2) -> Contractor:
        return LandmarkContractor(self, q, rounds)


def landmark_problem(outliers: int = 0, seed: int = 0) -> LandmarkProblem:
    """The benchmark problem: 6 landmarks, noise uniform in +-BOUND_M, ``outliers`` measurements moved 3 m."""
    rng = np.random.default_rng(seed)
    x, y, th = TRUTH
    dx, dy = LANDMARKS[:, 0] - x, LANDMARKS[:, 1] - y
    u = math.cos(th) * dx + math.sin(th) * dy + rng.uniform(-0.5, 0.5, len(dx)) * BOUND_M
    v = -math.sin(th) * dx + math.cos(th) * dy + rng.uniform(-0.5, 0.5, len(dx)) * BOUND_M
    u[:outliers] += 3.0
    v[:outliers] -= 3.0
    return LandmarkProblem(LANDMARKS, u - BOUND_M, u + BOUND_M, v - BOUND_M, v + BOUND_M, TRUTH.copy(), outliers)


def _columns(lo, hi, rows):
    return (IntervalArray(lo[rows, 0], hi[rows, 0]), IntervalArray(lo[rows, 1], hi[rows, 1]),
            IntervalArray(lo[rows, 2], hi[rows, 2]))  # fmt: skip


class LandmarkTest(Leaf):
    """For each landmark j: R(theta)^T (L_j - c) inside [u_j] x [v_j] -> 1, outside -> 0."""

    def __init__(self, problem: LandmarkProblem) -> None:
        super().__init__(len(problem.landmarks), "landmark")
        self.p = problem

    def evaluate(self, lo, hi, rows, cols):
        x, y, th = _columns(lo, hi, rows)
        c, s = th.cos(), th.sin()
        dx = IntervalArray.point(self.p.landmarks[cols, 0]) - x
        dy = IntervalArray.point(self.p.landmarks[cols, 1]) - y
        u = c * dx + s * dy
        v = c * dy - s * dx
        ul, uh, vl, vh = self.p.u_lo[cols], self.p.u_hi[cols], self.p.v_lo[cols], self.p.v_hi[cols]
        surely = (u.lo >= ul) & (u.hi <= uh) & (v.lo >= vl) & (v.hi <= vh)
        possibly = (u.hi >= ul) & (u.lo <= uh) & (v.hi >= vl) & (v.lo <= vh)
        return b.from_bounds(surely, possibly)


def direction_range(x: IntervalArray, y: IntervalArray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Angles of the vectors of box [x] x [y]: (lo, hi, known) with hi - lo < pi where known.

    Unknown (the whole circle) when the box holds the origin. Otherwise the extreme directions are
    at corners. atan2 jumps on the negative x-axis; a box that meets it (and not the origin) does
    not meet the positive one, so there the directions are those of -v plus pi, which are
    continuous on the box (decided by exact comparisons, so no rounding can put a corner on the
    wrong side of the jump).
    """
    holds_origin = (x.lo <= 0) & (x.hi >= 0) & (y.lo <= 0) & (y.hi >= 0)
    across = (x.lo < 0) & (y.lo <= 0) & (y.hi >= 0)
    flip = np.where(across, -1.0, 1.0)
    angles = np.stack([np.arctan2(flip * cy, flip * cx) for cx in (x.lo, x.hi) for cy in (y.lo, y.hi)])
    turn = np.where(across, math.pi, 0.0)
    return turn + angles.min(axis=0) - ANGLE_SLACK, turn + angles.max(axis=0) + ANGLE_SLACK, ~holds_origin


def intersect_periodic(lo: np.ndarray, hi: np.ndarray, a: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Hull of [lo, hi] intersected with the union over k of [a + 2 pi k, c + 2 pi k] (c - a < 2 pi)."""
    k0 = np.floor((lo - c) / TWO_PI)
    new_lo, new_hi = np.full_like(lo, np.inf), np.full_like(hi, -np.inf)
    for dk in range(4):
        shift = (k0 + dk) * TWO_PI
        i_lo, i_hi = np.maximum(lo, a + shift - ANGLE_SLACK), np.minimum(hi, c + shift + ANGLE_SLACK)
        ok = i_lo <= i_hi
        new_lo = np.where(ok, np.minimum(new_lo, i_lo), new_lo)
        new_hi = np.where(ok, np.maximum(new_hi, i_hi), new_hi)
    return new_lo, new_hi


class LandmarkContractor(Contractor):
    """Forward-backward contractor of the landmark constraints L_j - c = R(theta) (u_j, v_j).

    All landmarks are contracted from the same box at once (arrays (m, n)); the results are
    intersected (q = 0) or q-intersected by projection (the (m - q)-th smallest lower end and the
    (m - q)-th largest upper end per dimension), which keeps every point satisfying at least m - q
    constraints. ``rounds`` repeats the whole step so that a narrower theta narrows x, y again.
    """

    def __init__(self, problem: LandmarkProblem, q: int = 0, rounds: int = 2) -> None:
        m = len(problem.landmarks)
        if not 0 <= q < m:
            raise ValueError(f"q must be in [0, {m}), got {q}")
        self.q, self.rounds = q, rounds
        self.lx, self.ly = problem.landmarks[:, 0][:, None], problem.landmarks[:, 1][:, None]
        self.u = IntervalArray(problem.u_lo[:, None], problem.u_hi[:, None])
        self.v = IntervalArray(problem.v_lo[:, None], problem.v_hi[:, None])
        self.uv_lo, self.uv_hi, self.uv_known = direction_range(self.u, self.v)
        norm2 = self.u.square() + self.v.square()
        self.norm2_lo, self.norm2_hi = norm2.lo, norm2.hi

    def contract(self, lo, hi):
        for _ in range(self.rounds):
            alive = ~is_empty(lo, hi)
            if not alive.any():
                break
            c_lo, c_hi = self._each(lo[alive], hi[alive])
            k = len(self.lx) - self.q
            lo, hi = lo.copy(), hi.copy()
            lo[alive] = np.maximum(lo[alive], np.partition(c_lo, k - 1, axis=0)[k - 1])
            hi[alive] = np.minimum(hi[alive], -np.partition(-c_hi, k - 1, axis=0)[k - 1])
        return lo, hi

    def _each(self, lo, hi):
        """Each landmark's contraction of each box: arrays (m, n, 3), empty as (+inf, -inf)."""
        x = IntervalArray(lo[None, :, 0], hi[None, :, 0])
        th = IntervalArray(lo[None, :, 2], hi[None, :, 2])
        c, s = th.cos(), th.sin()
        # x = L_x - (cos u - sin v), y = L_y - (sin u + cos v)
        fx = IntervalArray.point(self.lx) - (c * self.u - s * self.v)
        fy = IntervalArray.point(self.ly) - (s * self.u + c * self.v)
        x_lo, x_hi = np.maximum(x.lo, fx.lo), np.minimum(x.hi, fx.hi)
        y_lo, y_hi = np.maximum(lo[None, :, 1], fy.lo), np.minimum(hi[None, :, 1], fy.hi)
        dx = IntervalArray.point(self.lx) - IntervalArray(x_lo, x_hi)
        dy = IntervalArray.point(self.ly) - IntervalArray(y_lo, y_hi)
        # |L - c|^2 = u^2 + v^2
        d2 = dx.square() + dy.square()
        empty = (d2.lo > self.norm2_hi) | (d2.hi < self.norm2_lo) | (x_lo > x_hi) | (y_lo > y_hi)
        # theta = direction(L - c) - direction(u, v)
        w_lo, w_hi, w_known = direction_range(dx, dy)
        t_lo, t_hi = intersect_periodic(th.lo, th.hi, w_lo - self.uv_hi, w_hi - self.uv_lo)
        use = w_known & self.uv_known
        t_lo = np.where(use, t_lo, th.lo)
        t_hi = np.where(use, t_hi, th.hi)
        empty |= t_lo > t_hi
        out_lo = np.where(empty[..., None], np.inf, np.stack((x_lo, y_lo, t_lo), axis=-1))
        out_hi = np.where(empty[..., None], -np.inf, np.stack((x_hi, y_hi, t_hi), axis=-1))
        return out_lo, out_hi

"""Ground truth as evidence: cleaning (invalid, frozen), and the sparse-truth judge, decided
exactly and never claiming more than the reachable set allows."""

import math
import random
from fractions import Fraction

import pytest

from hilloc.evaluation.truth import INSIDE, OUTSIDE, UNDECIDED, GroundTruth, TruthFilter, judge
from hilloc.frames import MocapFrame, RigidBodyPose
from hilloc.geometry import ConvexPolygon


def frame(t, x, y, valid=True, heading=0.0, number=0):
    return MocapFrame(number, t, t, t, (RigidBodyPose("robot", 1, x, y, heading, 0.25, valid, 0.0002),))


def track(*samples):
    truth = GroundTruth("robot")
    for t, x, y in samples:
        truth.add(frame(t, x, y))
    return truth


def box(cx, cy, half):
    return ConvexPolygon.box(cx - half, cy - half, cx + half, cy + half)


def test_invalid_and_frozen_frames_are_left_out_and_counted():
    keep = TruthFilter("robot")
    frames = [
        frame(0.00, 0.10, 0.20),
        frame(0.01, 0.11, 0.20),
        frame(0.02, 0.11, 0.20),  # frozen: Motive lost the body and repeats its last pose
        frame(0.03, 0.11, 0.20),
        frame(0.04, 0.186, 0.20),  # the jump when it finds it again: a measurement
        frame(0.05, math.nan, 0.2),  # not finite
        frame(0.06, 0.19, 0.2, valid=False),
        frame(0.035, 0.20, 0.2),  # not later than the last frame kept
        MocapFrame(9, 0.07, 0.07, 0.07, ()),
    ]
    kept = [f.t_received_s for f in frames if keep.accept(f.t_received_s, f.body("robot"))]
    assert kept == [0.00, 0.01, 0.04]
    c = keep.counts
    assert (c.kept, c.frozen, c.invalid, c.out_of_order, c.absent) == (3, 2, 2, 1, 1)
    assert "2 frozen repeats" in c.lines("robot")[0]


def test_dense_truth_reduces_to_the_point_test():
    truth = track((1.0, 0.0, 0.0), (1.0 + 1 / 120, 0.0008, 0.0))  # 0.1 m/s
    at = 1.0 + 1 / 240
    assert judge(truth, at, box(0.0, 0.0, 0.01), box(0.0, 0.0, 0.5), 0.2, 0.1).marker == INSIDE
    assert judge(truth, at, box(0.05, 0.0, 0.01), box(0.0, 0.0, 0.5), 0.2, 0.1).marker == OUTSIDE
    check = judge(truth, at, box(0.0, 0.0, 0.01), box(0.0, 0.0, 0.5), 0.2, 0.1)
    assert check.body == INSIDE and check.reach_m == pytest.approx(0.1 / 240)
    assert judge(truth, 0.5, box(0, 0, 1), box(0, 0, 1), 0.2, 0.1) is None  # before the first frame
    assert judge(truth, 2.0, box(0, 0, 1), box(0, 0, 1), 0.2, 0.1) is None  # after the last


def test_sparse_truth_judges_the_reachable_set_not_an_interpolated_point():
    # 4 Hz truth: 0.4 s apart; the robot at up to 0.1 m/s can be 20 mm from either frame at mid-gap.
    truth = track((10.0, 0.0, 0.0), (10.4, 0.02, 0.0))
    body = box(0.0, 0.0, 1.0)
    # A 30 mm set around the interpolated point: a point test would say inside; the reachable
    # set (20 mm disks) is not all inside it.
    check = judge(truth, 10.2, box(0.01, 0.0, 0.015), body, 0.2, 0.1)
    assert check.marker == UNDECIDED and check.reach_m == pytest.approx(0.02)
    assert judge(truth, 10.2, box(0.01, 0.0, 0.04), body, 0.2, 0.1).marker == INSIDE
    assert judge(truth, 10.2, box(0.2, 0.0, 0.05), body, 0.2, 0.1).marker == OUTSIDE
    # Near a frame the nearer disk is small, and decides.
    assert judge(truth, 10.01, box(0.0, 0.0, 0.004), body, 0.2, 0.1).marker == INSIDE
    # The body set must hold the robot disk around every reachable point.
    assert judge(truth, 10.2, box(0.01, 0, 0.04), box(0.01, 0, 0.2 + 0.005), 0.2, 0.1).body == UNDECIDED
    assert judge(truth, 10.2, box(0.01, 0, 0.04), box(0.01, 0, 0.2 + 0.035), 0.2, 0.1).body == INSIDE
    assert judge(truth, 10.2, box(0.01, 0, 0.04), box(0.01, 0, 0.15), 0.2, 0.1).body == OUTSIDE


def test_truth_faster_than_v_max_is_not_used():
    truth = track((0.0, 0.0, 0.0), (0.25, 0.1, 0.0))  # 0.4 m/s against a bound of 0.1
    check = judge(truth, 0.1, box(0.05, 0.0, 1.0), box(0.05, 0.0, 2.0), 0.2, 0.1)
    assert not check.consistent and check.marker == UNDECIDED


def _exact_inside(points, p) -> bool:
    """An independent exact point-in-convex-polygon test (closed) on the floats' values."""
    x, y = Fraction(p[0]), Fraction(p[1])
    n = len(points)
    for k in range(n):
        (ax, ay), (bx, by) = (tuple(map(Fraction, points[k])), tuple(map(Fraction, points[(k + 1) % n])))
        if (bx - ax) * (y - ay) - (by - ay) * (x - ax) < 0:
            return False
    return True


def test_verdicts_on_the_boundary_are_exact():
    rng = random.Random(3)
    polygon = ConvexPolygon.hull([(0.1, 0.1), (0.7, 0.13), (0.9, 0.61), (0.33, 0.87), (0.05, 0.4)])
    pts = polygon.points
    seen = {INSIDE: 0, OUTSIDE: 0}
    for _ in range(3000):
        k = rng.randrange(len(pts))
        (ax, ay), (bx, by) = pts[k], pts[(k + 1) % len(pts)]
        w = rng.random()
        # On the edge up to float rounding, nudged by a few ulps either way.
        px = ax + w * (bx - ax)
        py = ay + w * (by - ay)
        for _ in range(rng.randrange(3)):
            px = math.nextafter(px, rng.choice((-1.0, 2.0)))
        truth = track((5.0, px, py))
        verdict = judge(truth, 5.0, polygon, box(0.5, 0.5, 5.0), 0.0, 0.1).marker
        assert verdict == (INSIDE if _exact_inside(pts, (px, py)) else OUTSIDE)
        seen[verdict] += 1
    assert seen[INSIDE] > 300 and seen[OUTSIDE] > 300  # the guard is really exercised


def test_the_judge_never_claims_more_than_the_truth_allows():
    """A robot at up to v_max, truth every 0.17-0.46 s: for a set holding the true position the
    verdict is never OUTSIDE, for one missing it never INSIDE."""
    rng = random.Random(7)
    v_max = 0.1
    for _ in range(200):
        t, x, y = 0.0, 0.0, 0.0
        samples, path = [], []
        for _ in range(6):
            samples.append((t, x, y))
            dt = rng.uniform(0.17, 0.46)
            steps = 20
            for _ in range(steps):  # wander at up to v_max between truth frames
                a, v = rng.uniform(-math.pi, math.pi), rng.uniform(0, v_max)
                x, y, t = x + v * dt / steps * math.cos(a), y + v * dt / steps * math.sin(a), t + dt / steps
                path.append((t, x, y))
        truth = track(*samples)
        for tt, px, py in rng.sample(path[:-20], 10):
            holding = box(px + rng.uniform(-0.01, 0.01), py + rng.uniform(-0.01, 0.01), 0.012)
            missing = box(px + 0.05, py, 0.02)
            big = box(0, 0, 5)
            assert judge(truth, tt, holding, big, 0.0, v_max).marker != OUTSIDE
            assert judge(truth, tt, missing, big, 0.0, v_max).marker != INSIDE

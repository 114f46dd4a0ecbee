"""Contractors compose like codac's (&, |, q-intersection) and never lose a solution; the landmark problem."""

import math

import mpmath
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from hilloc.intervals.contractors import Contractor, is_empty, qinter
from hilloc.intervals.landmarks import (
    DOMAIN_HI,
    DOMAIN_LO,
    LANDMARKS,
    LandmarkContractor,
    LandmarkProblem,
    landmark_problem,
)
from hilloc.intervals.paver import pave


class KeepBox(Contractor):
    """The constraint p in [a, b]: intersect with it."""

    def __init__(self, a, b):
        self.a, self.b = np.asarray(a, float), np.asarray(b, float)

    def contract(self, lo, hi):
        return np.maximum(lo, self.a), np.minimum(hi, self.b)


def test_and_or_qinter_semantics():
    lo, hi = np.array([[0.0, 0.0]]), np.array([[10.0, 10.0]])
    a, b, c = KeepBox([1, 1], [4, 4]), KeepBox([3, 2], [6, 5]), KeepBox([8, 8], [9, 9])
    got = (a & b).contract(lo, hi)
    assert got[0].tolist() == [[3, 2]] and got[1].tolist() == [[4, 4]]
    got = (a | c).contract(lo, hi)
    assert got[0].tolist() == [[1, 1]] and got[1].tolist() == [[9, 9]]
    assert is_empty(*(a & c).contract(lo, hi))[0]
    got = qinter([a, b, c], 1).contract(lo, hi)  # points in >= 2 of the 3 boxes: [3, 4] x [2, 4] ...
    assert got[0].tolist() == [[3, 2]] and got[1].tolist() == [[6, 5]]  # ... enclosed by projection
    got = qinter([a, b, c], 2).contract(lo, hi)  # in >= 1: the hull of all three
    assert got[0].tolist() == [[1, 1]] and got[1].tolist() == [[9, 9]]


def exact_landmark_measurements(pose, noise):
    """Landmarks in the robot frame at ``pose`` (50 digits) plus noise, and a check that pose is feasible."""
    with mpmath.workdps(50):
        x, y, th = (mpmath.mpf(float(v)) for v in pose)
        exact = [(mpmath.cos(th) * (lx - x) + mpmath.sin(th) * (ly - y),
                  -mpmath.sin(th) * (lx - x) + mpmath.cos(th) * (ly - y)) for lx, ly in LANDMARKS]  # fmt: skip
        u = np.array([float(e[0]) for e in exact]) + noise[:, 0]
        v = np.array([float(e[1]) for e in exact]) + noise[:, 1]
        problem = LandmarkProblem(LANDMARKS, u - 0.05, u + 0.05, v - 0.05, v + 0.05, np.asarray(pose), 0)
        feasible = [problem.u_lo[j] <= e[0] <= problem.u_hi[j] and problem.v_lo[j] <= e[1] <= problem.v_hi[j]
                    for j, e in enumerate(exact)]  # fmt: skip
    return problem, feasible


@settings(max_examples=150)
@given(
    st.tuples(st.floats(-9, 9), st.floats(-9, 9), st.floats(0, 2 * math.pi)),
    st.lists(st.floats(-0.049, 0.049), min_size=12, max_size=12),
    st.tuples(st.floats(0, 2), st.floats(0, 2), st.floats(0, 1.5)),
    st.tuples(st.floats(0, 1), st.floats(0, 1), st.floats(0, 1)),
    st.integers(0, 2),
)
def test_landmark_contractor_keeps_every_feasible_point(pose, noise, half, where, corrupted):
    pose = np.array(pose)
    noise = np.array(noise).reshape(6, 2)
    noise[:corrupted] += 2.5  # gross outliers
    problem, feasible = exact_landmark_measurements(pose, noise)
    assert sum(not f for f in feasible) == corrupted
    half = np.array(half)
    lo = pose - half * np.array(where)
    hi = pose + half * (1 - np.array(where))
    lo, hi = np.minimum(lo, pose), np.maximum(hi, pose)
    c_lo, c_hi = LandmarkContractor(problem, q=corrupted).contract(lo[None], hi[None])
    assert np.all(c_lo[0] <= pose) and np.all(pose <= c_hi[0])


def test_landmark_paving_holds_the_truth_with_and_without_outliers():
    for q in (0, 2):
        problem = landmark_problem(outliers=q)
        with_ctc = pave(DOMAIN_LO, DOMAIN_HI, problem.test(q), 0.04, contractor=problem.contractor(q))
        plain = pave(DOMAIN_LO, DOMAIN_HI, problem.test(q), 0.04)
        assert with_ctc.contains(problem.truth) and plain.contains(problem.truth)
        assert with_ctc.volume_outer <= plain.volume_outer
    assert pave(DOMAIN_LO, DOMAIN_HI, landmark_problem(outliers=2).test(0), 0.04).is_empty

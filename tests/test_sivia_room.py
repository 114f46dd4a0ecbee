"""The localization tests of Kieffer et al. 2000 (remoteness eq. 10 / Table B.1, in_room eq. 20, leg_in
Prop. 1), checked against the point functions evaluated in 50-digit arithmetic."""

import math

import mpmath
import numpy as np
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from hilloc.intervals import boolean as b
from hilloc.intervals.boxes import IntervalArray
from hilloc.intervals.cases import PAPER_MAP, case, sonar_ring
from hilloc.intervals.room import (
    DataAssociation,
    InRoom,
    LegIn,
    RangeData,
    RoomMap,
    in_room_boxes,
    point_ranges,
    winding_inside,
)

RING = sonar_ring()


def mp_ranges(room, pose):
    with mpmath.workdps(50):
        return point_ranges(room, RING, [mpmath.mpf(float(v)) for v in pose], lib=mpmath)


@st.composite
def box_and_point(draw):
    """A configuration box in the hall or the bay (inside the room) and a point of it."""
    cx = draw(st.floats(-8.5, 8.5))
    cy = draw(st.sampled_from([draw(st.floats(-1.5, 8.5)), draw(st.floats(-8.5, -4.8))]))
    if -6 < cx < -4 and 4 < cy < 6:  # keep the robot off the pillar
        cx -= 2.5
    half = np.array([draw(st.floats(0.0, 0.4)), draw(st.floats(0.0, 0.4)), draw(st.floats(0.0, 0.3))])
    centre = np.array([cx, cy, draw(st.floats(0.0, 2 * math.pi))])
    lo, hi = centre - half, centre + half
    t = np.array([draw(st.floats(0, 1)) for _ in range(3)])
    return lo, hi, np.minimum(hi, np.maximum(lo, lo + t * (hi - lo)))


@settings(max_examples=60)
@given(box_and_point())
def test_interval_remoteness_contains_the_exact_remoteness_of_every_point(data):
    lo, hi, p = data
    exact = mp_ranges(PAPER_MAP, p)
    ranges = RangeData(np.ones(RING.size), np.full(RING.size, 0.5))
    dat = DataAssociation(PAPER_MAP, RING, ranges)
    rows = np.zeros(RING.size, dtype=int)
    cols = np.arange(RING.size)
    from hilloc.intervals.room import _offset_points, remoteness_boxes

    sx, sy = _offset_points(lo[None], hi[None], rows, dat.radius, dat.angle)
    heading = IntervalArray(np.full(RING.size, lo[2]), np.full(RING.size, hi[2])) + RING.heading[cols]
    r = remoteness_boxes(sx, sy, heading, RING.half_aperture, PAPER_MAP)
    for i, value in enumerate(exact):
        assert mpmath.mpf(float(r.lo[i])) <= value <= mpmath.mpf(float(r.hi[i])), (i, value, r.lo[i], r.hi[i])


def test_dat_holds_at_the_truth_and_fails_far_from_it():
    problem = case(1)
    dat = DataAssociation(problem.room, problem.ring, problem.ranges)
    truth = problem.truth
    at_truth = dat(truth[None], truth[None])[0]
    assert np.all(at_truth != b.FALSE)
    elsewhere = np.array([[5.0, -1.0, 1.0]])
    assert np.any(dat(elsewhere, elsewhere)[0] == b.FALSE)


def test_winding_number_inside_outside_and_in_the_pillar():
    x = np.array([0.0, 0.0, -5.0, 11.0, 8.5, 0.0])
    y = np.array([0.0, -6.0, 5.0, 0.0, -6.0, -3.1])  # hall, bay, pillar, outside, right of bay, in the door
    inside, decided = winding_inside(x, y, PAPER_MAP)
    assert list(inside) == [True, True, False, False, False, True] and decided.all()


def test_in_room_boxes_decides_only_boxes_clear_of_walls():
    lo = np.array([[-1.0, 0.0], [-5.2, 4.8], [-10.5, 0.0], [10.5, 0.0]])
    hi = np.array([[1.0, 2.0], [-4.8, 5.2], [-9.5, 1.0], [11.5, 1.0]])
    v = in_room_boxes(IntervalArray(lo[:, 0], hi[:, 0]), IntervalArray(lo[:, 1], hi[:, 1]), PAPER_MAP)
    assert list(v) == [b.TRUE, b.FALSE, b.UNKNOWN, b.FALSE]
    box = np.array([[-11.0, -11.0, 0.0]]), np.array([[11.0, 11.0, 1.0]])
    assert InRoom(PAPER_MAP)(*box)[0, 0] == b.UNKNOWN


@settings(max_examples=200)
@given(st.floats(-9.5, 9.5), st.floats(-9.5, 9.5), st.floats(0, 2 * math.pi), st.floats(0.3, 12.0))
def test_proposition_1_leg_in_false_implies_dat_false(x, y, th, d):
    """Where leg_in_i is 0 on a configuration, the exact remoteness r_i is below [d_i] (dat_i = 0)."""
    pose = np.array([x, y, th])
    ranges = RangeData(np.full(RING.size, d), np.full(RING.size, 0.02))
    leg = LegIn(PAPER_MAP, RING, ranges)(pose[None], pose[None])[0]
    rejected = np.nonzero(leg == b.FALSE)[0]
    if len(rejected):
        exact = mp_ranges(PAPER_MAP, pose)
        for i in rejected:
            assert exact[i] < mpmath.mpf(float(ranges.lower[i]))


def test_map_loops_are_validated():
    try:
        RoomMap.from_loops([[(0.0, 0.0), (1.0, 0.0)]])
    except ValueError as e:
        assert "at least 3 vertices" in str(e)
    else:
        raise AssertionError("a two-vertex loop was accepted")


@settings(max_examples=60)
@given(box_and_point(), st.floats(0.5, 1.5), st.floats(0.005, 0.1))
def test_dat_decisions_agree_with_the_exact_remoteness(data, scale, alpha):
    """dat_i (with the far-segment cut) says 1 only if the exact r_i is in [d_i], 0 only if it is not."""
    lo, hi, p = data
    exact = mp_ranges(PAPER_MAP, p)
    assume(all(mpmath.isfinite(r) for r in exact))  # a sensor outside the room may see no face
    d = np.array([float(r) * scale for r in exact])
    ranges = RangeData(d, np.full(RING.size, alpha))
    values = DataAssociation(PAPER_MAP, RING, ranges)(lo[None], hi[None])[0]
    for i, r in enumerate(exact):
        holds = mpmath.mpf(float(ranges.lower[i])) <= r <= mpmath.mpf(float(ranges.upper[i]))
        if values[i] == b.TRUE:
            assert holds, (i, r)
        if values[i] == b.FALSE:
            assert not holds, (i, r)

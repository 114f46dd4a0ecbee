"""Masked SIVIA (Kieffer et al. 2000, Tables 2-3) as a batch paver, and the guarantee on random rooms."""

import math
from fractions import Fraction

import mpmath
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hilloc.intervals import boolean as b
from hilloc.intervals.boxes import IntervalArray
from hilloc.intervals.cases import HEADING_PERIOD, Problem, sonar_ring
from hilloc.intervals.inclusion import Leaf, all_of, qrelaxed
from hilloc.intervals.paver import connected_components, merge_siblings, pave
from hilloc.intervals.room import RangeData, RoomMap, point_ranges


class InDisk(Leaf):
    """x^2 + y^2 <= r^2, for each radius of a family."""

    def __init__(self, radii):
        super().__init__(len(radii), "disk")
        self.r2 = np.asarray(radii, float) ** 2

    def evaluate(self, lo, hi, rows, cols):
        x, y = IntervalArray(lo[rows, 0], hi[rows, 0]), IntervalArray(lo[rows, 1], hi[rows, 1])
        s = x.square() + y.square()
        return b.from_bounds(s.hi <= self.r2[cols], s.lo <= self.r2[cols])


def exactly_in_disk(x, y, r=1):
    return Fraction(x) ** 2 + Fraction(y) ** 2 <= r * r


def test_outer_holds_the_disk_and_inner_lies_in_it():
    paving = pave(np.array([-2.0, -2.0]), np.array([2.0, 2.0]), all_of(InDisk([1.0])), eps=0.05)
    rng = np.random.default_rng(0)
    pts = rng.uniform(-1, 1, (4000, 2))
    for x, y in pts:
        if exactly_in_disk(x, y):
            assert paving.contains(np.array([x, y]))
    for lo, hi in zip(paving.inner_lo, paving.inner_hi, strict=True):
        for cx in (lo[0], hi[0]):
            for cy in (lo[1], hi[1]):
                assert exactly_in_disk(cx, cy)
    assert paving.volume_inner < math.pi < paving.volume_outer < math.pi + 0.6
    assert paving.components() == 1


def test_masks_change_the_work_not_the_result():
    test = qrelaxed(InDisk([1.0, 1.2, 0.8]), 1)  # inside at least two of three disks: the 1.0 disk
    masked = pave(np.array([-2.0, -2.0]), np.array([2.0, 2.0]), test, eps=0.05, masked=True)
    plain = pave(np.array([-2.0, -2.0]), np.array([2.0, 2.0]), test, eps=0.05, masked=False)
    assert np.array_equal(masked.outer_lo, plain.outer_lo) and np.array_equal(masked.outer_hi, plain.outer_hi)
    assert masked.evaluations["disk"] < plain.evaluations["disk"]


def test_a_search_from_the_previous_leaves_finds_the_sets_of_a_search_from_scratch():
    """OMNE's chain (docs/sivia.md): the q search's leaves tile the domain and seed the q + 1 search."""
    family = InDisk([0.5, 0.8, 1.0, 1.2, 1.5])
    lo0, hi0 = np.array([-2.0, -2.0]), np.array([2.0, 2.0])
    leaves = None
    for q in range(4):
        test = all_of(family) if q == 0 else qrelaxed(family, q)
        chained = pave(lo0, hi0, test, 0.05, seeds=leaves, keep_leaves=True)
        scratch = pave(lo0, hi0, test, 0.05)
        for kind in ("outer", "inner"):
            for side in ("lo", "hi"):
                assert np.array_equal(getattr(chained, f"{kind}_{side}"), getattr(scratch, f"{kind}_{side}"))
        assert len(chained.inner_lo) > 0
        if q > 0:
            assert chained.evaluations["disk"] < scratch.evaluations["disk"]
        leaves = chained.leaves
        # The leaves tile the domain: binary bisections of [-2, 2]^2, so the float sum is exact.
        assert np.prod(leaves.hi - leaves.lo, axis=1).sum() == 16.0


def test_seeds_need_a_test_on_the_same_leaves():
    lo0, hi0 = np.array([-2.0, -2.0]), np.array([2.0, 2.0])
    family = InDisk([1.0, 2.0])
    first = pave(lo0, hi0, all_of(family), 0.5, keep_leaves=True)
    pave(lo0, hi0, qrelaxed(family, 1), 0.5, seeds=first.leaves)  # same leaves: fine
    for other in (qrelaxed(InDisk([1.0, 2.0, 3.0]), 1), qrelaxed(InDisk([3.0, 4.0]), 1)):  # other width, other leaf
        with pytest.raises(ValueError, match="masks of other leaf tests"):
            pave(lo0, hi0, other, 0.5, seeds=first.leaves)


def test_merge_joins_exact_siblings_only():
    lo = np.array([[0.0, 0.0], [0.5, 0.0], [0.0, 0.5]])
    hi = np.array([[0.5, 0.5], [1.0, 0.5], [0.5, 1.0]])
    mlo, mhi = merge_siblings(lo, hi, np.array([4, 5, 6]))
    assert sorted(map(tuple, np.c_[mlo, mhi])) == [(0.0, 0.0, 1.0, 0.5), (0.0, 0.5, 0.5, 1.0)]


def test_components_wrap_around_the_heading():
    lo = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 6.0], [5.0, 5.0, 1.0]])
    hi = np.array([[1.0, 1.0, 0.5], [1.0, 1.0, 2 * math.pi], [6.0, 6.0, 2.0]])
    assert connected_components(lo, hi, {})[0] == 3
    assert connected_components(lo, hi, HEADING_PERIOD)[0] == 2


# ------------------------------------------------------------------ the guarantee on random rooms

ALPHA = 0.02
RING = sonar_ring(8)


def eighths(draw, lo, hi):
    return draw(st.integers(int(lo * 8), int(hi * 8))) / 8  # exact binary coordinates


@st.composite
def scenes(draw):
    w, h = eighths(draw, 4, 7), eighths(draw, 4, 7)
    px, py = eighths(draw, 1.5, w - 1.5), eighths(draw, 1.5, h - 1.5)
    side = eighths(draw, 0.25, 0.75)
    pillar = [(px, py), (px, py + side), (px + side, py + side), (px + side, py)]
    room = RoomMap.from_loops([[(0.0, 0.0), (w, 0.0), (w, h), (0.0, h)], pillar])
    x, y = draw(st.floats(0.8, w - 0.8)), draw(st.floats(0.8, h - 0.8))
    if px - 0.8 < x < px + side + 0.8 and py - 0.8 < y < py + side + 0.8:
        x = px - 0.8 if px > 2 else px + side + 0.8
    truth = np.array([x, y, draw(st.floats(0, 2 * math.pi))])
    factors = [draw(st.floats(1 / (1 + ALPHA) + 1e-6, 1 / (1 - ALPHA) - 1e-6)) for _ in range(RING.size)]
    outliers = draw(st.lists(st.integers(0, RING.size - 1), max_size=2, unique=True))
    wild = [draw(st.floats(0.3, 9.0)) for _ in outliers]
    return room, truth, factors, outliers, wild, draw(st.integers(0, 1))


@settings(max_examples=12)
@given(scenes())
def test_the_truth_is_inside_the_outer_approximation(scene):
    room, truth, factors, outliers, wild, extra_q = scene
    with mpmath.workdps(50):
        exact = point_ranges(room, RING, [mpmath.mpf(float(v)) for v in truth], lib=mpmath)
        d = np.array([float(r) * f for r, f in zip(exact, factors, strict=True)])
        d[outliers] = wild
        data = RangeData(d, np.full(RING.size, ALPHA))
        good = [i for i in range(RING.size) if i not in outliers]
        for i in good:  # decided in 50 digits: the bounds really hold for the non-outliers
            assert mpmath.mpf(float(data.lower[i])) <= exact[i] <= mpmath.mpf(float(data.upper[i]))
    problem = Problem(0, room, RING, data, truth, True, len(outliers))
    q = len(outliers) + extra_q
    lo = np.array([-0.5, -0.5, 0.0])
    hi = np.array([room.ax.max() + 0.5, room.ay.max() + 0.5, math.nextafter(2 * math.pi, math.inf)])
    paving = pave(lo, hi, problem.test(q), eps=0.3)
    assert paving.contains(truth)

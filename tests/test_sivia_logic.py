"""Boolean intervals (Kieffer et al. 2000, Table 1, eq. 14, Theorem 1) and outward-rounded interval arrays."""

import math
from fractions import Fraction

import mpmath
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from hilloc.intervals import boolean as b
from hilloc.intervals.boolean import BoolInterval as B
from hilloc.intervals.boxes import IntervalArray, down, up

ZERO, ONE, BOTH = B.FALSE, B.TRUE, B.UNKNOWN


def as_set(v):
    return {ZERO: {0}, ONE: {1}, BOTH: {0, 1}}[v]


def from_set(s):
    return {frozenset({0}): ZERO, frozenset({1}): ONE, frozenset({0, 1}): BOTH}[frozenset(s)]


@pytest.mark.parametrize("x", [ZERO, ONE, BOTH])
@pytest.mark.parametrize("y", [ZERO, ONE, BOTH])
def test_table_1_is_the_set_image_of_and_or(x, y):
    assert x & y == from_set({p & q for p in as_set(x) for q in as_set(y)})
    assert x | y == from_set({p | q for p in as_set(x) for q in as_set(y)})
    assert ~x == from_set({1 - p for p in as_set(x)})


def test_table_1_spot_values():
    assert BOTH & ONE == BOTH and BOTH & ZERO == ZERO and BOTH | ONE == ONE and BOTH | ZERO == BOTH


def test_qrelaxed_example_of_section_4_1():
    values = np.array([[b.TRUE, b.UNKNOWN, b.FALSE, b.TRUE]])
    assert b.qrelaxed_and(values, 0)[0] == b.FALSE
    assert b.qrelaxed_and(values, 1)[0] == b.UNKNOWN
    assert b.qrelaxed_and(values, 2)[0] == b.TRUE


@given(st.lists(st.sampled_from([ZERO, ONE, BOTH]), min_size=1, max_size=6), st.integers(0, 6))
def test_qrelaxed_is_the_set_image_of_at_least_m_minus_q_true(values, q):
    m = len(values)
    possible = set()
    for combo in np.ndindex(*(len(as_set(v)) for v in values)):
        picked = [sorted(as_set(v))[i] for v, i in zip(values, combo, strict=True)]
        possible.add(int(sum(picked) >= m - q))
    got = b.qrelaxed_and(np.array([values], dtype=np.uint8), q)[0]
    assert got == from_set(possible)
    if q == 0:
        assert b.all_of(np.array([values], dtype=np.uint8))[0] == got


def test_theorem_1_strengthening_and_chi():
    t = np.array([b.TRUE, b.UNKNOWN, b.UNKNOWN, b.FALSE], dtype=np.uint8)
    u = np.array([b.UNKNOWN, b.FALSE, b.TRUE, b.UNKNOWN], dtype=np.uint8)
    assert list(b.strengthen(t, u)) == [b.TRUE, b.FALSE, b.UNKNOWN, b.FALSE]
    lo, hi = b.chi(np.array([b.TRUE, b.FALSE, b.UNKNOWN]), 1.0, 2.0, 5.0, math.inf)
    assert list(lo) == [1.0, 5.0, 1.0] and list(hi) == [2.0, math.inf, math.inf]


# ------------------------------------------------------------------ interval arrays, decided exactly

finite = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)
tiny_or_any = st.one_of(finite, st.floats(-1e-300, 1e-300), st.just(0.0))


@given(tiny_or_any)
def test_outward_steps_move_strictly_outward(x):
    assert down(np.float64(x)) < x < up(np.float64(x))


@st.composite
def interval_with_point(draw, lo=-1e3, hi=1e3):
    a, c = sorted((draw(st.floats(lo, hi)), draw(st.floats(lo, hi))))
    t = Fraction(draw(st.integers(0, 1000)), 1000)
    return (a, c), Fraction(a) + t * (Fraction(c) - Fraction(a))


def ia(pair):
    return IntervalArray(np.array([pair[0]]), np.array([pair[1]]))


def inside(value, x: IntervalArray) -> bool:
    return Fraction(float(x.lo[0])) <= value <= Fraction(float(x.hi[0]))


@given(interval_with_point(), interval_with_point(), finite)
def test_arithmetic_contains_the_exact_results(xa, yb, c):
    (x, a), (y, bb) = xa, yb
    X, Y = ia(x), ia(y)
    assert inside(a + bb, X + Y)
    assert inside(a - bb, X - Y)
    assert inside(a * bb, X * Y)
    assert inside(a * Fraction(c), X.scale(c))
    assert inside(a * a, X.square())
    assert inside(abs(a), X.abs())


def mp_inside(value, x: IntervalArray) -> bool:
    return mpmath.mpf(float(x.lo[0])) <= value <= mpmath.mpf(float(x.hi[0]))


@given(interval_with_point(-40, 40))
def test_sqrt_and_trigonometry_contain_the_60_digit_values(xa):
    x, a = xa
    X = ia(x)
    with mpmath.workdps(60):
        p = mpmath.mpf(a.numerator) / a.denominator
        assert mp_inside(mpmath.cos(p), X.cos())
        assert mp_inside(mpmath.sin(p), X.sin())
        if a >= 0:
            assert mp_inside(mpmath.sqrt(p), X.sqrt())


def test_trigonometry_finds_extrema_inside():
    x = IntervalArray(np.array([-0.1, 1.5, 3.0, 0.5]), np.array([0.1, 1.7, 3.3, 0.6]))
    c, s = x.cos(), x.sin()
    assert c.hi[0] == 1.0 and s.hi[1] == 1.0 and c.lo[2] == -1.0
    assert 0.8 < c.lo[3] < c.hi[3] < 0.9

"""Interval arithmetic contains the exact image of every point of its operands."""

import math
from fractions import Fraction

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hilloc.geometry import Interval
from hilloc.geometry import interval as iv

finite = st.floats(-1e3, 1e3, allow_nan=False)


@st.composite
def intervals_with_point(draw, lo=-1e3, hi=1e3):
    a = draw(st.floats(lo, hi))
    b = draw(st.floats(lo, hi))
    lo_, hi_ = min(a, b), max(a, b)
    t = draw(st.floats(0, 1))
    return Interval(lo_, hi_), min(hi_, max(lo_, lo_ + t * (hi_ - lo_)))


@settings(max_examples=300)
@given(intervals_with_point(), intervals_with_point())
def test_arithmetic_contains_the_exact_results(xa, yb):
    """Decided in rationals: the exact sum, difference, product and quotient of two floats
    of the operands lie in the computed interval (removing the outward rounding fails)."""
    (x, a), (y, b) = xa, yb
    fa, fb = Fraction(a), Fraction(b)
    results = [(fa + fb, x + y), (fa - fb, x - y), (fa * fb, x * y)]
    if not (y.lo <= 0 <= y.hi):
        results.append((fa / fb, x / y))
    for exact, got in results:
        assert got.lo == -math.inf or Fraction(got.lo) <= exact
        assert got.hi == math.inf or exact <= Fraction(got.hi)


def test_sums_that_round_are_widened():
    """0.1 + 0.2 rounds: the exact sum of the two floats must be strictly inside."""
    s = Interval.point(0.1) + Interval.point(0.2)
    assert Fraction(s.lo) < Fraction(0.1) + Fraction(0.2) < Fraction(s.hi)
    p = Interval.point(0.1) * Interval.point(3.0)
    assert Fraction(p.lo) < Fraction(0.1) * 3 < Fraction(p.hi)
    q = Interval.point(1.0) / Interval.point(3.0)
    assert Fraction(q.lo) < Fraction(1, 3) < Fraction(q.hi)


@given(intervals_with_point(), intervals_with_point())
def test_arithmetic_contains_pointwise_results(xa, yb):
    (x, a), (y, b) = xa, yb
    assert a + b in x + y
    assert a - b in x - y
    assert a * b in x * y
    if not (y.lo <= 0 <= y.hi):
        assert a / b in x / y


@given(intervals_with_point(-20, 20))
def test_trigonometry_contains_pointwise_results(xa):
    x, a = xa
    assert math.sin(a) in iv.sin(x)
    assert math.cos(a) in iv.cos(x)


def test_trig_extrema_are_found_inside_the_interval():
    assert iv.cos(Interval(-0.1, 0.1)).hi == 1.0
    assert iv.sin(Interval(1.5, 1.7)).hi == 1.0
    assert iv.cos(Interval(3.0, 3.3)).lo == -1.0
    narrow = iv.cos(Interval(0.5, 0.6))
    assert narrow.hi < 0.9 and narrow.lo > 0.8


def test_rounding_is_outward():
    x = Interval.point(0.1) + Interval.point(0.2)
    assert x.lo < 0.1 + 0.2 < x.hi or x.lo < 0.3 < x.hi


def test_bad_input_is_named():
    with pytest.raises(ValueError, match="lo <= hi"):
        Interval(1.0, 0.0)

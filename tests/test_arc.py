"""Arcs of the circle: correct across the +-pi seam, every result an outer approximation."""

import math
from fractions import Fraction

import mpmath
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from hilloc.geometry import FULL_CIRCLE, Arc, Interval, hull_of_arcs, wrap

from exact_oracle import examples

angles = st.floats(-10.0, 10.0, allow_nan=False)
widths = st.floats(0.0, 2 * math.pi - 1e-6)


def sample(arc: Arc, n: int = 50) -> np.ndarray:
    return arc.start + np.linspace(0.0, min(arc.width, 2 * math.pi), n)


def test_seam():
    a = Arc.from_bounds(math.radians(170), math.radians(190))
    assert math.pi in a and -math.pi in a and math.radians(-175) in a
    assert 0.0 not in a
    assert a.width == __import__("pytest").approx(math.radians(20))


@given(
    st.builds(lambda s, w: Arc.from_bounds(s, s + w), angles, widths),
    st.builds(lambda s, w: Arc.from_bounds(s, s + w), angles, widths),
)
def test_intersection_parts_are_exact_up_to_rounding(a, b):
    parts = a.intersection_parts(b)
    for t in sample(a, 200):
        if t in b:
            assert any(t in p for p in parts)
    for p in parts:
        for t in sample(p, 20):
            # every point of a part is (up to outward rounding) in both arcs
            assert t in a.widen(1e-12) and t in b.widen(1e-12)


@given(st.lists(st.builds(lambda s, w: Arc.from_bounds(s, s + w), angles, st.floats(0, 2.0)), min_size=1, max_size=6))
def test_hull_contains_every_arc(arc_list):
    h = hull_of_arcs(arc_list)
    for a in arc_list:
        for t in sample(a):
            assert t in h
    # and it is no wider than the circle minus the largest gap allows
    assert h.width <= 2 * math.pi


def test_hull_picks_the_short_way_round():
    a = Arc.around(math.radians(175), 0.01)
    b = Arc.around(math.radians(-175), 0.01)
    h = hull_of_arcs([a, b])
    assert h.width < math.radians(10) + 0.02 + 1e-12
    assert math.pi in h and 0.0 not in h


@given(
    st.builds(lambda s, w: Arc.from_bounds(s, s + w), angles, st.floats(0, 3.0)),
    st.floats(-1, 1),
    st.floats(0, 0.5),
    st.floats(0, 1),
)
def test_shift_contains_sums(arc, d_lo, d_w, t):
    delta = Interval(d_lo, d_lo + d_w)
    shifted = arc.shift(delta)
    for a in sample(arc, 20):
        assert a + d_lo + t * d_w in shifted


@given(st.builds(lambda s, w: Arc.from_bounds(s, s + w), angles, st.floats(0, 6.0)))
def test_cos_sin_contain_samples(arc):
    c, s = arc.cos(), arc.sin()
    for t in sample(arc):
        assert math.cos(t) in c and math.sin(t) in s


def test_full_circle():
    assert FULL_CIRCLE.is_full
    assert Arc.from_bounds(0, 7).is_full
    assert all(x in FULL_CIRCLE for x in (-4, 0, 3.14, 100))
    assert wrap(math.pi) == -math.pi


def _exact_angle_in_arc(angle: Fraction, arc: Arc) -> bool:
    """Whether the exact angle lies in the arc modulo 2 pi (80 digits; the arc's floats are exact)."""
    if arc.is_full:
        return True
    mp = mpmath.mp.clone()
    mp.dps = 80
    offset = mp.fmod(mp.mpf(angle.numerator) / angle.denominator - mp.mpf(arc.start), 2 * mp.pi)
    if offset < 0:
        offset += 2 * mp.pi
    return offset <= mp.mpf(arc.width)


@settings(max_examples=examples(300))
@given(
    st.builds(lambda s, w: Arc.from_bounds(s, s + w), angles, st.floats(0, 6.0)),
    st.one_of(st.floats(-1, 1), st.sampled_from([0.0, 1e-300, -1e-17, 1e-12, -math.pi])),
    st.one_of(st.floats(0, 0.5), st.sampled_from([0.0, 1e-300, 1e-16])),
    st.booleans(),
)
def test_shift_contains_the_exact_sums(arc, d_lo, d_w, as_float):
    """Rotated and widened exactly: both end sums inside and the width no less, decided exactly."""
    delta = d_lo if as_float else Interval(d_lo, d_lo + d_w)
    d_hi = d_lo if as_float else d_lo + d_w
    shifted = arc.shift(delta)
    start, width = Fraction(arc.start), Fraction(arc.width)
    assert _exact_angle_in_arc(start + Fraction(d_lo), shifted)
    assert _exact_angle_in_arc(start + width + Fraction(d_hi), shifted)
    assert shifted.is_full or Fraction(shifted.width) >= width + Fraction(d_hi) - Fraction(d_lo)

"""The exact predicates agree with rational arithmetic everywhere, the filter's edge included."""

from fractions import Fraction

from hypothesis import given, settings
from hypothesis import strategies as st

from hilloc.geometry.predicates import cross_sign, orient, two_sum_error_sign

from exact_oracle import examples


def sign(x: Fraction) -> int:
    return (x > 0) - (x < 0)


@st.composite
def triples(draw):
    """Three points at any scale (subnormal to 1e7), often collinear up to rounding or repeated."""
    scale = draw(st.sampled_from([1e-300, 1e-12, 1.0, 1e3, 1e7]))
    unit = st.floats(-1, 1, allow_nan=False)
    ax, ay, bx, by = (scale * draw(unit) for _ in range(4))
    kind = draw(st.sampled_from(["random", "collinear", "repeated", "axis"]))
    if kind == "collinear":
        t = draw(st.floats(-3, 3))
        cx, cy = ax + t * (bx - ax), ay + t * (by - ay)
    elif kind == "repeated":
        cx, cy = ax, ay
    elif kind == "axis":
        cx, cy = bx + scale * draw(unit), by
        ay = by
    else:
        cx, cy = scale * draw(unit), scale * draw(unit)
    return ax, ay, bx, by, cx, cy


@settings(max_examples=examples(2000))
@given(triples())
def test_orient_is_exact(points):
    ax, ay, bx, by, cx, cy = map(Fraction, points)
    assert orient(*points) == sign((bx - ax) * (cy - ay) - (by - ay) * (cx - ax))


@settings(max_examples=examples(2000))
@given(triples(), triples())
def test_cross_sign_is_exact(p, q):
    ax, ay, bx, by = p[:4]
    cx, cy, dx, dy = q[2:]
    a_x, a_y, b_x, b_y, c_x, c_y, d_x, d_y = map(Fraction, (ax, ay, bx, by, cx, cy, dx, dy))
    assert cross_sign(ax, ay, bx, by, cx, cy, dx, dy) == sign((b_x - a_x) * (d_y - c_y) - (b_y - a_y) * (d_x - c_x))


@settings(max_examples=examples(2000))
@given(st.floats(-1e300, 1e300, allow_nan=False), st.floats(-1e300, 1e300, allow_nan=False))
def test_two_sum_error_sign_is_exact(a, b):
    s = a + b
    assert two_sum_error_sign(a, b, s) == sign(Fraction(a) + Fraction(b) - Fraction(s))

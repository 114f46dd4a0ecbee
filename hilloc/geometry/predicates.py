"""Exact geometric predicates on float coordinates (a float filter, then exact rationals).

The sign of a 2x2 determinant of coordinate differences decides convexity, hull
membership and the order of edge directions. Computed in floating point it can be
wrong near zero; Shewchuk's static filter ("Adaptive precision floating-point
arithmetic and fast robust geometric predicates", 1997, orient2d bound A) says when the
float sign is certain, and otherwise the determinant is evaluated exactly with
integers (each float is an integer times a power of two). So the answers
are exact for the points as stored: no tolerance anywhere.
"""

from __future__ import annotations

# The filter constants are defined with the compiled kernels (numba's cache follows changes
# of that file only), so that both always read the same values.
from hilloc.geometry._kernels import CROSS_FILTER, ORIENT_FILTER, UNDERFLOW_GUARD

__all__ = ["CROSS_FILTER", "ORIENT_FILTER", "UNDERFLOW_GUARD", "cross_sign", "orient", "two_sum_error_sign"]


def orient(ax: float, ay: float, bx: float, by: float, cx: float, cy: float) -> int:
    """Sign of (b - a) x (c - a): +1 if a, b, c turn counter-clockwise, -1 clockwise, 0 collinear."""
    left = (bx - ax) * (cy - ay)
    right = (by - ay) * (cx - ax)
    det = left - right
    bound = ORIENT_FILTER * (abs(left) + abs(right)) + UNDERFLOW_GUARD
    if det > bound:
        return 1
    if det < -bound:
        return -1
    if left == 0.0 and right == 0.0 and (bx - ax == 0.0 or cy - ay == 0.0) and (by - ay == 0.0 or cx - ax == 0.0):
        # Both products are exactly zero (a zero difference is exact).
        return 0
    return _exact_cross_sign(ax, ay, bx, by, ax, ay, cx, cy)


def cross_sign(ax: float, ay: float, bx: float, by: float, cx: float, cy: float, dx: float, dy: float) -> int:
    """Sign of (b - a) x (d - c): the turn from the direction a->b to the direction c->d."""
    ex, ey, fx, fy = bx - ax, by - ay, dx - cx, dy - cy
    left = ex * fy
    right = ey * fx
    det = left - right
    bound = CROSS_FILTER * (abs(left) + abs(right)) + UNDERFLOW_GUARD
    if det > bound:
        return 1
    if det < -bound:
        return -1
    return _exact_cross_sign(ax, ay, bx, by, cx, cy, dx, dy)


def two_sum_error_sign(a: float, b: float, s: float) -> int:
    """Sign of (a + b) - s exactly, for s = fl(a + b) (Knuth's TwoSum: the error is a float)."""
    bb = s - a
    err = (a - (s - bb)) + (b - bb)
    return (err > 0) - (err < 0)


def _exact_cross_sign(ax: float, ay: float, bx: float, by: float, cx: float, cy: float, dx: float, dy: float) -> int:
    """Sign of (b - a) x (d - c) in exact integer arithmetic: every float is an integer times
    a power of two, so all eight are scaled to one power of two first."""
    ratios = [v.as_integer_ratio() for v in (ax, ay, bx, by, cx, cy, dx, dy)]
    scale = max(den for _, den in ratios)
    a_x, a_y, b_x, b_y, c_x, c_y, d_x, d_y = (num * (scale // den) for num, den in ratios)
    det = (b_x - a_x) * (d_y - c_y) - (b_y - a_y) * (d_x - c_x)
    return (det > 0) - (det < 0)

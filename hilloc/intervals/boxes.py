"""Outward-rounded interval arithmetic on numpy arrays (the batch counterpart of geometry.interval).

An ``IntervalArray`` holds elementwise intervals [lo, hi] of finite reals (an upper end may be
+inf where noted). Every operation computes its endpoints in float64 and pushes them outward
(``down``/``up``: by 4 units in the last place relative plus the smallest normal number, which
covers the half-ulp error of each correctly rounded +, -, *, /, sqrt and of the push itself; it
is exact in the sense of the proof in docs/sivia.md and 10x cheaper than ``np.nextafter``), so each
result contains the exact image of its operands. numpy's
float64 sin and cos are not guaranteed correctly rounded (SIMD paths are documented to 4 ulps),
so their results are widened by ``TRIG_SLACK``, which exceeds 4 ulps of any value in [-1, 1].
A box batch is a pair of (n, d) arrays ``lo``, ``hi``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hilloc.intervals import kernels

#: Absolute widening of sin/cos results: 9 ulps of 1.0, above numpy's documented 4-ulp error.
TRIG_SLACK = 2e-15
TWO_PI = 2.0 * math.pi


#: Relative push 2^-51 = 4 u (u = 2^-53, the unit roundoff) and absolute push 2^-1022.
_REL = 2.0**-51
_ABS = 2.0**-1022


def down(x: np.ndarray) -> np.ndarray:
    """A float <= the real that x approximates to within half an ulp (x < +inf; -inf stays)."""
    x = np.asarray(x, dtype=float)
    t = np.abs(x, out=np.empty_like(x))
    t *= _REL
    t += _ABS
    np.subtract(x, t, out=t)
    return np.fmin(x, t, out=t)


def up(x: np.ndarray) -> np.ndarray:
    """A float >= the real that x approximates to within half an ulp (x > -inf; +inf stays)."""
    x = np.asarray(x, dtype=float)
    t = np.abs(x, out=np.empty_like(x))
    t *= _REL
    t += _ABS
    np.add(x, t, out=t)
    return np.fmax(x, t, out=t)


@dataclass(frozen=True, slots=True)
class IntervalArray:
    """Elementwise closed intervals; ``lo`` and ``hi`` broadcast together."""

    lo: np.ndarray
    hi: np.ndarray

    @classmethod
    def point(cls, x) -> IntervalArray:
        x = np.asarray(x, dtype=float)
        return cls(x, x)

    def __add__(self, other: IntervalArray | float | np.ndarray) -> IntervalArray:
        o = _as_ia(other)
        return IntervalArray(down(self.lo + o.lo), up(self.hi + o.hi))

    __radd__ = __add__

    def __sub__(self, other: IntervalArray | float | np.ndarray) -> IntervalArray:
        o = _as_ia(other)
        return IntervalArray(down(self.lo - o.hi), up(self.hi - o.lo))

    def __rsub__(self, other: float | np.ndarray) -> IntervalArray:
        return _as_ia(other) - self

    def __neg__(self) -> IntervalArray:
        return IntervalArray(-self.hi, -self.lo)

    def __mul__(self, other: IntervalArray | float | np.ndarray) -> IntervalArray:
        if not isinstance(other, IntervalArray):
            return self.scale(other)
        p = (self.lo * other.lo, self.lo * other.hi, self.hi * other.lo, self.hi * other.hi)
        lo = np.minimum(np.minimum(p[0], p[1]), np.minimum(p[2], p[3]))
        hi = np.maximum(np.maximum(p[0], p[1]), np.maximum(p[2], p[3]))
        return IntervalArray(down(lo), up(hi))

    __rmul__ = __mul__

    def scale(self, c: float | np.ndarray) -> IntervalArray:
        """Multiplication by exact finite float constants c (elementwise)."""
        a, b = c * self.lo, c * self.hi
        return IntervalArray(down(np.minimum(a, b)), up(np.maximum(a, b)))

    def square(self) -> IntervalArray:
        """x^2, tighter than x * x (both factors are the same number)."""
        a, b = np.abs(self.lo), np.abs(self.hi)
        big, small = np.maximum(a, b), np.minimum(a, b)
        straddles = (self.lo <= 0) & (self.hi >= 0)
        return IntervalArray(np.where(straddles, 0.0, np.maximum(0.0, down(small * small))), up(big * big))

    def sqrt(self) -> IntervalArray:
        """Square root of the non-negative part (negative parts are clipped to 0)."""
        return IntervalArray(np.maximum(0.0, down(np.sqrt(np.maximum(self.lo, 0.0)))),
                             up(np.sqrt(np.maximum(self.hi, 0.0))))  # fmt: skip

    def abs(self) -> IntervalArray:
        a, b = np.abs(self.lo), np.abs(self.hi)
        straddles = (self.lo <= 0) & (self.hi >= 0)
        return IntervalArray(np.where(straddles, 0.0, np.minimum(a, b)), np.maximum(a, b))

    def cos(self) -> IntervalArray:
        return _periodic_range(np.cos, self, phase=0.0)

    def sin(self) -> IntervalArray:
        return _periodic_range(np.sin, self, phase=math.pi / 2)

    def __getitem__(self, index) -> IntervalArray:
        return IntervalArray(np.broadcast_to(self.lo, self.shape)[index], np.broadcast_to(self.hi, self.shape)[index])

    @property
    def shape(self) -> tuple[int, ...]:
        return np.broadcast_shapes(np.shape(self.lo), np.shape(self.hi))

    def positive(self) -> np.ndarray:
        """Boolean interval of ``x >= 0`` (see boolean.py)."""
        from hilloc.intervals.boolean import from_bounds

        return from_bounds(self.lo >= 0, self.hi >= 0)

    def nonpositive(self) -> np.ndarray:
        """Boolean interval of ``x <= 0``."""
        from hilloc.intervals.boolean import from_bounds

        return from_bounds(self.hi <= 0, self.lo <= 0)


def _as_ia(x) -> IntervalArray:
    return x if isinstance(x, IntervalArray) else IntervalArray.point(x)


def _flat_pair(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether two arrays can go to a kernel as they are: 1-D, float64, contiguous, equal lengths."""
    return (isinstance(a, np.ndarray) and isinstance(b, np.ndarray) and a.ndim == 1 and a.shape == b.shape
            and a.dtype == np.float64 == b.dtype and a.flags.c_contiguous and b.flags.c_contiguous)  # fmt: skip


def _periodic_range(func, x: IntervalArray, phase: float, compiled: bool = kernels.AVAILABLE) -> IntervalArray:
    """Range of cos(t - phase) over x: the endpoint values, and +-1 where an extremum k*pi is inside.

    The extremum search is widened by a relative 1e-9 so that rounding in k never misses one
    (a spurious extremum only widens the result). ``compiled``: after numpy's sines or cosines
    of the ends, ``kernels.periodic_range`` does the rest (the same floats).
    """
    lo_v, hi_v = func(x.lo), func(x.hi)
    if compiled and _flat_pair(x.lo, x.hi):
        return IntervalArray(*kernels.periodic_range(x.lo, x.hi, lo_v, hi_v, phase, TRIG_SLACK, TWO_PI))
    lo = np.minimum(lo_v, hi_v)
    hi = np.maximum(lo_v, hi_v)
    start = (x.lo - phase) / math.pi
    stop = (x.hi - phase) / math.pi
    k_first = np.ceil(start - 1e-9 * (1.0 + np.abs(start)))
    # The first extremum at or after lo; the next one is of the other kind.
    has_first = k_first <= stop + 1e-9 * (1.0 + np.abs(stop))
    has_second = k_first + 1 <= stop + 1e-9 * (1.0 + np.abs(stop))
    first_is_max = np.mod(k_first, 2) == 0
    has_max = (has_first & first_is_max) | (has_second & ~first_is_max)
    has_min = (has_first & ~first_is_max) | (has_second & first_is_max)
    wide = ~np.isfinite(x.lo) | ~np.isfinite(x.hi) | (x.hi - x.lo >= TWO_PI)
    hi = np.where(has_max | wide, 1.0, np.minimum(1.0, hi + TRIG_SLACK))
    lo = np.where(has_min | wide, -1.0, np.maximum(-1.0, lo - TRIG_SLACK))
    return IntervalArray(lo, hi)


def bisect(lo: np.ndarray, hi: np.ndarray, scale: np.ndarray | None = None):
    """Bisect each box of an (n, d) batch across its widest (optionally scaled) dimension.

    Returns (lo_left, hi_left, lo_right, hi_right); the two halves share the midpoint plane.
    """
    w = hi - lo if scale is None else (hi - lo) * scale
    axis = np.argmax(w, axis=1)
    rows = np.arange(len(lo))
    mid = 0.5 * (lo[rows, axis] + hi[rows, axis])
    hi_left = hi.copy()
    hi_left[rows, axis] = mid
    lo_right = lo.copy()
    lo_right[rows, axis] = mid
    return lo, hi_left, lo_right, hi

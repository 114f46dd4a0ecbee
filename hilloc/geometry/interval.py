"""Real intervals with outward rounding.

Every operation returns an interval that contains the exact image of its
operands: endpoints computed in float64 are pushed one ulp outward after each
arithmetic operation, and a few ulps outward after each libm call (glibc's
sin and cos are accurate to within one ulp). This is what lets
the kinematic bounds of Li et al. 2023 eq. (4) and (6) be evaluated soundly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

_INF = math.inf
#: libm results are within 1 ulp of the exact value; push outward by this many ulps.
_LIBM_ULPS = 2


def _down(x: float, steps: int = 1) -> float:
    for _ in range(steps):
        x = math.nextafter(x, -_INF)
    return x


def _up(x: float, steps: int = 1) -> float:
    for _ in range(steps):
        x = math.nextafter(x, _INF)
    return x


@dataclass(frozen=True, slots=True)
class Interval:
    """A closed real interval [lo, hi] (lo <= hi; endpoints may be infinite)."""

    lo: float
    hi: float

    def __post_init__(self) -> None:
        if not self.lo <= self.hi:
            raise ValueError(f"Interval needs lo <= hi, got [{self.lo}, {self.hi}]")

    @classmethod
    def point(cls, x: float) -> Interval:
        return cls(x, x)

    @classmethod
    def around(cls, centre: float, radius: float) -> Interval:
        """[centre - radius, centre + radius], rounded outward."""
        if radius < 0:
            raise ValueError(f"Interval.around needs radius >= 0, got {radius}")
        return cls(_down(centre - radius), _up(centre + radius))

    @property
    def width(self) -> float:
        return _up(self.hi - self.lo)

    def __contains__(self, x: float) -> bool:
        return self.lo <= x <= self.hi

    def __neg__(self) -> Interval:
        return Interval(-self.hi, -self.lo)

    def __add__(self, other: Interval | float) -> Interval:
        o = _as_interval(other)
        return Interval(_down(self.lo + o.lo), _up(self.hi + o.hi))

    __radd__ = __add__

    def __sub__(self, other: Interval | float) -> Interval:
        o = _as_interval(other)
        return Interval(_down(self.lo - o.hi), _up(self.hi - o.lo))

    def __rsub__(self, other: float) -> Interval:
        return _as_interval(other) - self

    def __mul__(self, other: Interval | float) -> Interval:
        o = _as_interval(other)
        products = [_mul(a, b) for a in (self.lo, self.hi) for b in (o.lo, o.hi)]
        return Interval(_down(min(products)), _up(max(products)))

    __rmul__ = __mul__

    def __truediv__(self, other: Interval | float) -> Interval:
        o = _as_interval(other)
        if o.lo <= 0.0 <= o.hi:
            return Interval(-_INF, _INF)
        quotients = [a / b for a in (self.lo, self.hi) for b in (o.lo, o.hi)]
        return Interval(_down(min(quotients)), _up(max(quotients)))

    def __repr__(self) -> str:
        return f"Interval({self.lo!r}, {self.hi!r})"


def _mul(a: float, b: float) -> float:
    # 0 * inf is 0 for interval bounds (the infinite endpoint is never attained).
    if a == 0.0 or b == 0.0:
        return 0.0
    return a * b


def _as_interval(x: Interval | float) -> Interval:
    return x if isinstance(x, Interval) else Interval(float(x), float(x))


def cos(x: Interval) -> Interval:
    """Range of cos over x, found from the endpoints and the extrema k*pi inside."""
    return _periodic_range(math.cos, x, phase=0.0)


def sin(x: Interval) -> Interval:
    """Range of sin over x; sin(t) = cos(t - pi/2)."""
    return _periodic_range(math.sin, x, phase=math.pi / 2)


def _periodic_range(func, x: Interval, phase: float) -> Interval:
    if not (math.isfinite(x.lo) and math.isfinite(x.hi)) or x.hi - x.lo >= 2 * math.pi:
        return Interval(-1.0, 1.0)
    values = [func(x.lo), func(x.hi)]
    lo = min(values)
    hi = max(values)
    # Extrema of cos(t - phase) sit at t = phase + k*pi: +1 for even k, -1 for odd k.
    # The search range is widened slightly so that rounding in k never misses one.
    # Far from 0 the candidates t = phase + k*pi are computed to ~|t| ulps: both the range of
    # k and the window around x grow with the magnitude (extra candidates only widen).
    magnitude = abs(x.lo) + abs(x.hi)
    k_slack = 1e-9 + 8 * 2.0**-53 * magnitude
    window = 1e-12 + 16 * 2.0**-53 * magnitude
    k_first = math.floor((x.lo - phase) / math.pi - k_slack)
    k_last = math.ceil((x.hi - phase) / math.pi + k_slack)
    for k in range(k_first, k_last + 1):
        t = phase + k * math.pi
        if x.lo - window <= t <= x.hi + window:
            if k % 2 == 0:
                hi = 1.0
            else:
                lo = -1.0
    return Interval(max(-1.0, _down(lo, _LIBM_ULPS)), min(1.0, _up(hi, _LIBM_ULPS)))

"""Angle intervals on the circle (arcs), correct across the +-pi seam.

An ``Arc`` is the set of angles {start + t : 0 <= t <= width} taken modulo
2*pi, counter-clockwise from ``start``. Headings of sensors (L_theta,i) and of
the robot (P_theta) in Li et al. 2023 are arcs, and so are bearing ranges
(beta_min, beta_max of eq. 9). Every operation is an outer approximation:
where the exact result is two arcs and one arc is asked for, the smallest arc
containing both is returned, and normalising ``start`` into [-pi, pi) rounds
outward by a few ulps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from hilloc.geometry import interval as iv
from hilloc.geometry.interval import Interval

TWO_PI = 2.0 * math.pi
#: Slack added when an angle is reduced modulo 2*pi (the reduction is inexact by ~1e-16 rad).
_WRAP_SLACK = 1e-15


def wrap(angle: float) -> float:
    """The angle reduced to [-pi, pi)."""
    a = math.remainder(angle, TWO_PI)
    return -math.pi if a >= math.pi else a


@dataclass(frozen=True, slots=True)
class Arc:
    """Counter-clockwise arc from ``start`` (in [-pi, pi)) spanning ``width`` radians."""

    start: float
    width: float

    def __post_init__(self) -> None:
        if not (self.width >= 0.0) or math.isnan(self.start):
            raise ValueError(f"Arc needs width >= 0 and a start angle, got {self.start}, {self.width}")

    @classmethod
    def from_bounds(cls, lo: float, hi: float) -> Arc:
        """The arc from angle ``lo`` counter-clockwise to ``hi`` (hi >= lo, unwrapped)."""
        if hi < lo:
            raise ValueError(f"Arc.from_bounds needs hi >= lo, got [{lo}, {hi}]")
        width = hi - lo
        if width >= TWO_PI:
            return FULL_CIRCLE
        start = wrap(lo)
        slack = _WRAP_SLACK * (1.0 + abs(lo))
        return cls(wrap(start - slack), min(TWO_PI, math.nextafter(width, math.inf) + 2 * slack))

    @classmethod
    def around(cls, centre: float, half_width: float) -> Arc:
        """[centre - half_width, centre + half_width]."""
        if half_width < 0:
            raise ValueError(f"Arc.around needs half_width >= 0, got {half_width}")
        return cls.from_bounds(centre - half_width, centre + half_width)

    @property
    def is_full(self) -> bool:
        return self.width >= TWO_PI

    @property
    def lo(self) -> float:
        return self.start

    @property
    def hi(self) -> float:
        """End angle, unwrapped: ``start + width`` (may exceed pi)."""
        return self.start + self.width

    def __contains__(self, angle: float) -> bool:
        if self.is_full:
            return True
        # Generous by the rounding of the reduction, so that an endpoint computed as
        # start + width by the caller still counts as inside.
        slack = _WRAP_SLACK * (4.0 + abs(angle))
        offset = (angle - self.start) % TWO_PI
        return offset <= self.width + slack or offset >= TWO_PI - slack

    def as_interval(self) -> Interval:
        """The arc as a real interval [start, start + width] of unwrapped angles."""
        return Interval(self.start, math.nextafter(self.hi, math.inf))

    def shift(self, delta: Interval | float) -> Arc:
        """{a + d : a in self, d in delta}: the arc rotated and widened by an interval."""
        if self.is_full:
            return FULL_CIRCLE
        # as_interval() + delta, with the same outward roundings, without the intermediate values
        if isinstance(delta, Interval):
            d_lo, d_hi = delta.lo, delta.hi
        else:
            d_lo = d_hi = float(delta)
        hi = math.nextafter(self.start + self.width, math.inf)
        return Arc.from_bounds(math.nextafter(self.start + d_lo, -math.inf), math.nextafter(hi + d_hi, math.inf))

    def widen(self, margin: float) -> Arc:
        """The arc grown by ``margin`` radians at each end."""
        return self.shift(Interval(-margin, margin))

    def intersection_parts(self, other: Arc) -> list[Arc]:
        """The exact intersection as a list of 0, 1 or 2 arcs."""
        if self.is_full:
            return [other]
        if other.is_full:
            return [self]
        parts = []
        # Place other's start relative to self's start, in [0, 2*pi). The difference and its
        # reduction round (TWO_PI is not 2 pi): each overlap is widened by that slack, so an
        # exact overlap narrower than the rounding is kept (outer), never dropped.
        offset = (other.start - self.start) % TWO_PI
        slack = _WRAP_SLACK * (4.0 + abs(self.start) + abs(other.start))
        # Overlap of [0, w1] with [offset, offset + w2] and with [offset - 2pi, offset - 2pi + w2].
        for shift in (offset, offset - TWO_PI):
            lo = max(0.0, shift - slack)
            hi = min(self.width, shift + other.width + slack)
            if lo <= hi:
                parts.append(Arc.from_bounds(self.start + lo, self.start + hi))
        return parts

    def intersection(self, other: Arc) -> Arc | None:
        """The intersection, or the smallest arc holding both of its parts; None if empty."""
        parts = self.intersection_parts(other)
        if not parts:
            return None
        return hull_of_arcs(parts) if len(parts) > 1 else parts[0]

    def cos(self) -> Interval:
        return FULL_RANGE if self.is_full else iv.cos(self.as_interval())

    def sin(self) -> Interval:
        return FULL_RANGE if self.is_full else iv.sin(self.as_interval())

    def __repr__(self) -> str:
        return f"Arc(start={self.start!r}, width={self.width!r})"


FULL_CIRCLE = Arc(-math.pi, TWO_PI)
FULL_RANGE = Interval(-1.0, 1.0)


def hull_of_arcs(arcs: list[Arc]) -> Arc:
    """The smallest arc containing every arc given: the circle minus its largest free gap."""
    if not arcs:
        raise ValueError("hull_of_arcs needs at least one arc")
    if any(a.is_full for a in arcs):
        return FULL_CIRCLE
    if len(arcs) == 1:
        return arcs[0]
    # Merge arcs sorted by start, then find the largest uncovered gap on the circle.
    ordered = sorted(arcs, key=lambda a: a.start)
    merged: list[list[float]] = []
    for a in ordered:
        if merged and a.start <= merged[-1][1]:
            merged[-1][1] = max(merged[-1][1], a.hi)
        else:
            merged.append([a.start, a.hi])
    # Wrap-around: the last merged arc may run past +pi into the first ones.
    while len(merged) > 1 and merged[-1][1] - TWO_PI >= merged[0][0]:
        first = merged.pop(0)
        merged[-1][1] = max(merged[-1][1], first[1] + TWO_PI)
    if len(merged) == 1:
        lo, hi = merged[0]
        return Arc.from_bounds(lo, hi)
    best_gap, best_index = -1.0, 0
    for k in range(len(merged)):
        end = merged[k][1]
        next_start = merged[(k + 1) % len(merged)][0] + (TWO_PI if k + 1 == len(merged) else 0.0)
        gap = next_start - end
        if gap > best_gap:
            best_gap, best_index = gap, k
    if best_gap <= 0:
        return FULL_CIRCLE
    # The hull starts after the largest gap and ends where the gap begins.
    start = merged[(best_index + 1) % len(merged)][0]
    end = merged[best_index][1]
    if end < start:
        end += TWO_PI
    return Arc.from_bounds(start, end)

"""A guaranteed bound on a remote node's clock offset, from query/answer exchanges (pure).

Each node stamps its samples with its own clock. The service asks the node for its clock:
the question leaves at local time ``sent_s``, the node reads ``remote_s`` while answering,
the answer is back at ``received_s``. The node read its clock at some local time in
[sent_s, received_s], so the offset ``remote - local`` was then in
[remote_s - received_s, remote_s - sent_s]: an interval, whatever the network did (delays
need not be symmetric). Clocks may run at different rates: with a relative drift of at most
``drift_ppm``, the offset changes by at most drift * elapsed. The bound kept is the
intersection of every exchange's interval, each widened by the drift since; an empty
intersection means an assumption is violated (the drift bound is wrong or the node's clock
jumped), which the caller reports and starts over from. See docs/soundness.md, "Sensors on
other hosts". Every rounding is outward (``math.nextafter``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass


def _down(x: float) -> float:
    return math.nextafter(x, -math.inf)


def _up(x: float) -> float:
    return math.nextafter(x, math.inf)


@dataclass(frozen=True)
class ClockExchange:
    """One question and answer: local clock when it left and came back, the node's clock between."""

    sent_s: float
    remote_s: float
    received_s: float

    def __post_init__(self) -> None:
        values = (self.sent_s, self.remote_s, self.received_s)
        if not all(math.isfinite(v) for v in values) or self.received_s < self.sent_s:
            raise ValueError(f"clock exchange: expected finite times, received after sent; got {values}")


@dataclass(frozen=True)
class LocalTime:
    """A remote stamp on the local clock: ``time_s`` within ``bound_s`` of the true local time."""

    time_s: float
    bound_s: float


class ClockOffset:
    """The interval [low_s, high_s] holding ``remote - local`` at local time ``anchor_s``."""

    def __init__(self, drift_ppm: float = 100.0) -> None:
        if not (math.isfinite(drift_ppm) and drift_ppm >= 0):
            raise ValueError(f"drift_ppm: expected a finite rate >= 0, got {drift_ppm}")
        rate = drift_ppm / 1e6  # one rounding, then up: at least the bound (0 stays 0)
        self.drift = _up(rate) if rate else 0.0
        self.low_s: float | None = None
        self.high_s: float | None = None
        self.anchor_s: float | None = None
        self.exchanges = 0

    @property
    def known(self) -> bool:
        return self.anchor_s is not None

    def _widened(self, low: float, high: float, from_s: float, to_s: float) -> tuple[float, float]:
        grow = _up(self.drift * abs(to_s - from_s))
        return _down(low - grow), _up(high + grow)

    def add(self, exchange: ClockExchange) -> bool:
        """Intersect with one exchange (in the order they came back); False, bound left
        unchanged, if they do not meet."""
        e = exchange
        if self.known and e.received_s < self.anchor_s:
            raise ValueError(f"clock exchange back at {e.received_s} s, before the last one ({self.anchor_s} s)")
        # The node's reading happened somewhere in [sent, received]: the offset at ``received``
        # is the offset then, plus the drift over at most the round trip.
        low, high = self._widened(_down(e.remote_s - e.received_s), _up(e.remote_s - e.sent_s), e.sent_s,
                                  e.received_s)  # fmt: skip
        if self.known:
            old_low, old_high = self._widened(self.low_s, self.high_s, self.anchor_s, e.received_s)
            low, high = max(low, old_low), min(high, old_high)
            if low > high:
                return False
        self.low_s, self.high_s, self.anchor_s = low, high, e.received_s
        self.exchanges += 1
        return True

    def bound_s(self) -> float:
        """Half the interval's width at its anchor (inf before the first exchange)."""
        if not self.known:
            return math.inf
        return _up((self.high_s - self.low_s) / 2)

    def to_local(self, remote_s: float) -> LocalTime:
        """A time stamped by the node, on the local clock, with how far off it may be."""
        if not self.known:
            raise ValueError("no clock exchange yet: the offset is unknown")
        middle = (self.low_s + self.high_s) / 2
        local = remote_s - middle
        # With L the true local time and d = |L - anchor|: |L - local| = |offset(L) - middle|
        # <= half + drift d, and d <= |local - anchor| + |L - local|, so
        # d <= (|local - anchor| + half) / (1 - drift).
        half = _up(max(self.high_s - middle, middle - self.low_s))
        reach = _up(_up(abs(local - self.anchor_s) + half) / _down(1 - self.drift))
        bound = _up(half + _up(self.drift * reach))
        # ``remote_s - middle`` is rounded to nearest: half an ulp of the result.
        return LocalTime(local, _up(bound + math.ulp(local)))

"""The q-relaxed measurement update for the polytope tracker (Kieffer et al. 2000, eq. 14, 22, in polygons).

A step's sensors each give a constraint polygon C_i on a marker (the marker lies in C_i if the
sensor's bounds hold and one of its detections is the marker). The plain update keeps
P & C_1 & ... & C_m, which one sensor fooled by clutter (the bar occluded while a leg is seen) empties
or corrupts. The q-relaxed update keeps the points of P in all but at most q of the C_i:

    P_q = hull( union over S subset of {1..m}, |S| = m - q, of  P & (& of C_i, i in S) ),

the convex hull (an outer polygon) of that union; subsets larger than m - q give subsets of these
intersections, so they add nothing. With q = 0 it is the plain update. For the lab's three lidars
and q = 1 that is three pairwise intersections. Pure functions: the tracker calls them.

The lab folds one lidar's detections per update, so "q of a step's sensors" becomes q of a
*window*: ``ConstraintWindow`` keeps the constraints of the last k lidar updates, each with its
time, and the update keeps the points of the (propagated) set that lie in all but at most q of
them, each grown by how far the marker may have moved since it was measured. Sound as long as at
most q of any k consecutive updates are wrong (docs/sivia.md, "The q-relaxed update over a window").
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from itertools import combinations

from hilloc.estimators.types import Detection, SensorModel, SensorState
from hilloc.geometry import ConvexPolygon, Interval, hull_of


def qrelaxed_intersection(prior: ConvexPolygon, constraints: Sequence[ConvexPolygon], q: int) -> ConvexPolygon:
    """hull of the points of ``prior`` inside at least len(constraints) - q of ``constraints``."""
    if q < 0:
        raise ValueError(f"q must be >= 0, got {q}")
    need = len(constraints) - q
    if need <= 0 or prior.is_empty:
        return prior
    parts = []
    for subset in combinations(constraints, need):
        part = prior
        for c in subset:
            part = part.intersection(c)
            if part.is_empty:
                break
        parts.append(part)
    return hull_of(parts)


def sensor_constraint(sensor: SensorState, model: SensorModel, detections: Sequence[Detection],
                      arc_step_rad: float = 0.05) -> ConvexPolygon:  # fmt: skip
    """Where a marker seen by this sensor can be: the hull over its detections of L_xy + sector (eq. 13).

    The sector of a detection (bearing b, range r) holds the marker's offset from the sensor:
    directions in L_theta + b +- e_a and distances r +- e_r (an annular sector), the bounds widened
    by the detection's ``motion_slack_m`` (``Detection.widened_bounds``). Angle-only sensors would
    give unbounded cones, so a range bound is required.
    """
    if model.range_bound_m is None:
        raise ValueError("sensor_constraint needs a range-bearing sensor (range_bound_m set)")
    parts = []
    for det in detections:
        if det.range_m is None:
            raise ValueError("sensor_constraint: a detection has no range")
        e_a, e_r = det.widened_bounds(model.bearing_bound_rad, model.range_bound_m)
        directions = sensor.heading.shift(Interval(det.bearing_rad - e_a, det.bearing_rad + e_a))  # as eq. (13)
        sector = ConvexPolygon.annular_sector((0.0, 0.0), det.range_m - e_r, det.range_m + e_r, directions,
                                              arc_step_rad)  # fmt: skip
        parts.append(sensor.position.minkowski(sector))
    return hull_of(parts)


@dataclass(frozen=True)
class WindowEntry:
    """One lidar update's constraint on the marker at ``time_s`` (off by at most ``time_bound_s``)."""

    time_s: float
    time_bound_s: float
    constraint: ConvexPolygon


class ConstraintWindow:
    """The window of lidar updates the q-relaxed update weighs, of which at most ``outliers`` may be wrong:
    the last ``updates`` updates of any sensors, or (``updates`` None) each sensor's latest update.

    A wrong update is one whose assumptions fail (the bar not among its detections, e.g. occluded
    while a chair leg is seen, or a bound violated). ``relaxed`` is the q-relaxed update of eq.
    (14)/(22) over the window; ``clear`` forgets the window (after the set emptied: the assumption
    itself failed, so what the window holds is no evidence any more).
    """

    def __init__(self, outliers: int, updates: int | None = None) -> None:
        if not isinstance(outliers, int) or outliers < 1 or (
                updates is not None and not (isinstance(updates, int) and outliers < updates)):  # fmt: skip
            raise ValueError(f"ConstraintWindow needs integers 0 < outliers < updates, got {outliers}, {updates}")
        self.updates, self.outliers = updates, outliers
        self._last: deque[WindowEntry] = deque(maxlen=updates)
        self._latest: dict[int, WindowEntry] = {}

    @property
    def entries(self) -> tuple[WindowEntry, ...]:
        return tuple(self._last) if self.updates is not None else tuple(self._latest.values())

    def add(self, sensor: int, entry: WindowEntry) -> None:
        """Sensor ``sensor``'s update joins the window (replacing its previous one, per sensor)."""
        if self.updates is not None:
            self._last.append(entry)
        else:
            self._latest[sensor] = entry

    def clear(self) -> None:
        self._last.clear()
        self._latest.clear()

    def relaxed(self, prior: ConvexPolygon, grown: Sequence[ConvexPolygon]) -> ConvexPolygon:
        """The points of ``prior`` in all but at most q of ``grown``: the window's constraints, in
        ``entries`` order, each grown to the prior's time. While the window holds q or fewer
        updates the prior is returned (each of them may be wrong)."""
        if len(grown) != len(self.entries):
            raise ValueError(f"{len(grown)} grown constraints for a window of {len(self.entries)}")
        return qrelaxed_intersection(prior, grown, self.outliers)

"""The q-relaxed measurement update for the polytope tracker (Kieffer et al. 2000, eq. 14, 22, in polygons).

A step's sensors each give a constraint polygon C_i on a marker (the marker lies in C_i if the
sensor's bounds hold and one of its detections is the marker). The plain update keeps
P & C_1 & ... & C_m, which one sensor fooled by clutter (the bar occluded while a leg is seen) empties
or corrupts. The q-relaxed update keeps the points of P in all but at most q of the C_i:

    P_q = hull( union over S subset of {1..m}, |S| = m - q, of  P & (& of C_i, i in S) ),

the convex hull (an outer polygon) of that union; subsets larger than m - q give subsets of these
intersections, so they add nothing. With q = 0 it is the plain update. For the lab's three lidars
and q = 1 that is three pairwise intersections. Pure functions: the tracker calls them.
"""

from __future__ import annotations

from collections.abc import Sequence
from itertools import combinations

from hilloc.estimators.types import Detection, SensorModel, SensorState
from hilloc.geometry import Arc, ConvexPolygon, hull_of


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
    directions in L_theta + b +- e_a and distances r +- e_r (an annular sector). Angle-only
    sensors would give unbounded cones, so a range bound is required.
    """
    if model.range_bound_m is None:
        raise ValueError("sensor_constraint needs a range-bearing sensor (range_bound_m set)")
    parts = []
    for det in detections:
        if det.range_m is None:
            raise ValueError("sensor_constraint: a detection has no range")
        directions = Arc.from_bounds(sensor.heading.lo + det.bearing_rad - model.bearing_bound_rad,
                                     sensor.heading.hi + det.bearing_rad + model.bearing_bound_rad)  # fmt: skip
        sector = ConvexPolygon.annular_sector((0.0, 0.0), det.range_m - model.range_bound_m,
                                              det.range_m + model.range_bound_m, directions, arc_step_rad)  # fmt: skip
        parts.append(sensor.position.minkowski(sector))
    return hull_of(parts)

"""How a step's sets compare with the ground truth at one point (for display and summaries).

The sound verdict on sparse truth is ``hilloc.evaluation.truth.judge``; this measures, at
a given true position, whether the marker and the robot disk are inside their sets, the
marker set's area and the signed distance from the truth to its boundary.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from hilloc.estimators import LocalizerState
from hilloc.geometry import ConvexPolygon


@dataclass(frozen=True)
class Containment:
    """The check against ground truth at one step."""

    marker_inside: bool
    body_inside: bool
    marker_set_area_m2: float
    boundary_distance_m: float  # from the true marker to the set's boundary (< 0: outside)


def containment(state: LocalizerState, truth_xy: tuple[float, float], robot_radius_m: float) -> Containment:
    """Is the true marker inside P_1 and the true robot disk inside P_xy?"""
    marker = state.markers[0]
    return Containment(
        marker_inside=marker.contains(truth_xy),
        body_inside=state.body.contains_disk(truth_xy, robot_radius_m),
        marker_set_area_m2=marker.area,
        boundary_distance_m=signed_distance(marker, truth_xy),
    )


def signed_distance(polygon: ConvexPolygon, point: tuple[float, float]) -> float:
    """Distance from the point to the polygon's boundary, > 0 inside (-inf for a point or segment)."""
    pts = polygon.points
    n = len(pts)
    if n < 3:
        return -math.inf
    x, y = point
    inside = math.inf
    for k in range(n):
        (ax, ay), (bx, by) = pts[k], pts[(k + 1) % n]
        ex, ey = bx - ax, by - ay
        inside = min(inside, (ex * (y - ay) - ey * (x - ax)) / math.hypot(ex, ey))
    return inside

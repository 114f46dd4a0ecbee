"""Global (re)initialization of the lab tracker's marker set by set inversion (Kieffer et al. 2000).

When the tracked set empties, the lab pipeline restarts it from the whole field. This finds
instead, with the batch paver over the field, every marker position consistent with the last
scan of each lidar, allowing up to q lidars to be wrong (eq. 22: clutter, an occluded bar):

    lidar i is consistent with m  iff  some detection (b, r) of it has |m - s| in r +- e_r and
    direction(m - s) in h + b +- e_a for some s in L_xy,i and h in L_theta,i,

and returns the convex hull of the outer paving, cut to the field. Scans older than the
restart time are allowed for by ``displacement_m[i]`` (v_max times the scan's age): the marker was
within that distance of where it is now. Pure: the pipeline calls it with the scans it holds.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from hilloc.estimators.types import Detection, SensorModel, SensorState
from hilloc.geometry import ConvexPolygon
from hilloc.intervals import boolean as b
from hilloc.intervals.boxes import TWO_PI, IntervalArray
from hilloc.intervals.inclusion import Leaf, qrelaxed
from hilloc.intervals.landmarks import ANGLE_SLACK, direction_range, intersect_periodic
from hilloc.intervals.paver import pave


class LidarConsistent(Leaf):
    """For each lidar: the marker box is consistent with one of its detections (an OR over them)."""

    def __init__(self, sensors: Sequence[SensorState], models: Sequence[SensorModel],
                 detections: Sequence[Sequence[Detection]], displacement_m: Sequence[float]) -> None:  # fmt: skip
        super().__init__(len(sensors), "lidar")
        self.rows = []  # per lidar: (s_lo, s_hi, r_lo, r_hi, dir_lo, dir_hi, grow) arrays over detections
        for sensor, model, dets, grow in zip(sensors, models, detections, displacement_m, strict=True):
            if model.range_bound_m is None:
                raise ValueError("global_marker_set needs range-bearing sensors")
            xmin, ymin, xmax, ymax = sensor.position.bounds
            ranges = np.array([d.range_m for d in dets], dtype=float)
            bearings = np.array([d.bearing_rad for d in dets], dtype=float)
            self.rows.append((
                np.array([xmin, ymin]), np.array([xmax, ymax]),
                np.nextafter(ranges - model.range_bound_m, -np.inf), np.nextafter(ranges + model.range_bound_m, np.inf),
                sensor.heading.lo + bearings - model.bearing_bound_rad - ANGLE_SLACK,
                sensor.heading.hi + bearings + model.bearing_bound_rad + ANGLE_SLACK,
                float(grow),
            ))  # fmt: skip

    def evaluate(self, lo, hi, rows, cols):
        out = np.empty(len(rows), dtype=np.uint8)
        for i in np.unique(cols):
            sel = np.nonzero(cols == i)[0]
            s_lo, s_hi, r_lo, r_hi, a_lo, a_hi, grow = self.rows[i]
            if len(r_lo) == 0:
                out[sel] = b.FALSE  # no detection: this lidar cannot explain any marker position
                continue
            m_lo = np.nextafter(lo[rows[sel]] - grow, -np.inf)  # grown outward, rounded outward
            m_hi = np.nextafter(hi[rows[sel]] + grow, np.inf)
            # m - s over the marker box (grown by the displacement) and the sensor's position box
            dx = IntervalArray(m_lo[:, 0:1], m_hi[:, 0:1]) - IntervalArray(s_lo[0], s_hi[0])
            dy = IntervalArray(m_lo[:, 1:2], m_hi[:, 1:2]) - IntervalArray(s_lo[1], s_hi[1])
            dist = (dx.square() + dy.square()).sqrt()  # (n, 1) against detections (1, k)
            w_lo, w_hi, known = direction_range(dx, dy)
            in_range = b.from_bounds((dist.lo >= r_lo) & (dist.hi <= r_hi), (dist.hi >= r_lo) & (dist.lo <= r_hi))
            hit_lo, hit_hi = intersect_periodic(np.broadcast_to(w_lo, (len(sel), len(r_lo))),
                                                np.broadcast_to(w_hi, (len(sel), len(r_lo))), a_lo, a_hi)  # fmt: skip
            shift = TWO_PI * np.round((a_lo + a_hi - w_lo - w_hi) / (2 * TWO_PI))
            inside = (w_lo + shift >= a_lo) & (w_hi + shift <= a_hi)
            in_dir = b.from_bounds(known & inside, ~known | (hit_lo <= hit_hi))
            out[sel] = b.any_of(b.logical_and(in_range, in_dir), axis=1)
        return out


def global_marker_set(
    sensors: Sequence[SensorState],
    models: Sequence[SensorModel],
    detections: Mapping[int, Sequence[Detection]],
    field: ConvexPolygon,
    q: int = 1,
    eps_m: float = 0.02,
    displacement_m: Mapping[int, float] | None = None,
) -> ConvexPolygon:
    """The hull of the marker positions in ``field`` consistent with all but q lidars' detections.

    Lidars absent from ``detections`` count as having seen nothing (so they need q). Returns an
    empty polygon when no position is consistent (more than q lidars are wrong: report it).
    """
    n = len(sensors)
    dets = [list(detections.get(i, ())) for i in range(n)]
    moved = [0.0 if displacement_m is None else float(displacement_m.get(i, 0.0)) for i in range(n)]
    test = qrelaxed(LidarConsistent(sensors, models, dets, moved), q)
    xmin, ymin, xmax, ymax = field.bounds
    paving = pave(np.array([xmin, ymin]), np.array([xmax, ymax]), test, eps_m)
    if paving.is_empty:
        return ConvexPolygon.empty()
    corners = np.concatenate([paving.outer_lo, paving.outer_hi,
                              np.column_stack((paving.outer_lo[:, 0], paving.outer_hi[:, 1])),
                              np.column_stack((paving.outer_hi[:, 0], paving.outer_lo[:, 1]))])  # fmt: skip
    return ConvexPolygon.hull(corners).intersection(field)

"""Rerun recording of a SIVIA run (shell side): the map, the emission cones at the truth, the boxes.

Top-down 3-D with +Z up, as the other hilloc recordings. Entity tree: ``world/map`` (segments, their
reflecting side marked by short ticks), ``world/truth/cones`` (each cone's edges and the two arcs at
d_i (1 -+ alpha), as the paper's Fig. 8), ``world/truth/robot``, ``world/paving/outer`` and
``world/paving/inner`` (x-y projections, flat at z = 0) and ``world/paving/configurations`` (the
outer boxes in (x, y, theta) with theta drawn as height, 1 m per rad).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hilloc.intervals.cases import Problem
from hilloc.intervals.paver import Paving

_ARC_POINTS = 12


def cone_strips(problem: Problem, pose: np.ndarray) -> list[np.ndarray]:
    """Polylines of each sensor's cone at ``pose``, between the ranges d_i (1 - alpha) and d_i (1 + alpha)."""
    xc, yc, th = pose
    ring, ranges = problem.ring, problem.ranges
    strips = []
    for i in range(ring.size):
        sx = xc + np.cos(th) * ring.x[i] - np.sin(th) * ring.y[i]
        sy = yc + np.sin(th) * ring.x[i] + np.cos(th) * ring.y[i]
        angles = th + ring.heading[i] + np.linspace(-ring.half_aperture[i], ring.half_aperture[i], _ARC_POINTS)
        near, far = ranges.lower[i], ranges.upper[i]
        inner = np.column_stack((sx + near * np.cos(angles), sy + near * np.sin(angles)))
        outer = np.column_stack((sx + far * np.cos(angles), sy + far * np.sin(angles)))
        apex = np.array([[sx, sy]])
        strips.append(np.vstack((apex, outer, apex)))
        strips.append(inner)
    return strips


def _flat(strips) -> list[np.ndarray]:
    return [np.column_stack((s, np.zeros(len(s)))) for s in strips]


def record(path: Path, problem: Problem, paving: Paving) -> None:
    """Write ``path`` (.rrd) with the room, the truth's cones and the paving's boxes."""
    import rerun as rr

    rec = rr.RecordingStream("hilloc-sivia", recording_id=Path(path).stem)
    rec.set_sinks(rr.FileSink(str(path)))
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    segs = problem.room.segments()
    rec.log("world/map", rr.LineStrips3D(_flat(segs), colors=[[230, 230, 230]], radii=0.03), static=True)
    mid = segs.mean(axis=1)
    d = segs[:, 1] - segs[:, 0]
    normal = np.column_stack((-d[:, 1], d[:, 0])) / np.linalg.norm(d, axis=1)[:, None]
    ticks = np.stack((mid, mid + 0.3 * normal), axis=1)
    rec.log("world/map/reflecting_side", rr.LineStrips3D(_flat(ticks), colors=[[150, 150, 150]]), static=True)
    rec.log("world/truth/cones", rr.LineStrips3D(_flat(cone_strips(problem, problem.truth)),
                                                 colors=[[255, 160, 0]]), static=True)  # fmt: skip
    truth = [[problem.truth[0], problem.truth[1], 0.0]]
    rec.log("world/truth/robot", rr.Points3D(truth, radii=0.1, colors=[[250, 250, 250]]), static=True)
    for name, lo, hi, color in (
        ("outer", paving.outer_lo, paving.outer_hi, [40, 140, 220]),
        ("inner", paving.inner_lo, paving.inner_hi, [60, 200, 90]),
    ):
        if len(lo):
            centres = np.column_stack((0.5 * (lo[:, :2] + hi[:, :2]), np.zeros(len(lo))))
            sizes = np.column_stack((hi[:, :2] - lo[:, :2], np.zeros(len(lo))))
            rec.log(f"world/paving/{name}", rr.Boxes3D(centers=centres, sizes=sizes, colors=[color]), static=True)
    if len(paving.outer_lo):
        lo, hi = paving.outer_lo, paving.outer_hi
        rec.log("world/paving/configurations", rr.Boxes3D(centers=0.5 * (lo + hi), sizes=hi - lo,
                                                         colors=[[40, 140, 220, 90]]), static=True)  # fmt: skip
    rec.flush(timeout_sec=30.0)
    rec.disconnect()

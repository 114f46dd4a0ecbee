"""Global re-initialization of the lab tracker: the paver finds the marker from the lidars' last scans."""

import math
from fractions import Fraction

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from hilloc.estimators.global_init import global_marker_set
from hilloc.estimators.types import Detection, SensorModel
from hilloc.geometry import ConvexPolygon
from hilloc.simulation import lab
from hilloc.simulation.world import detect

MODELS = [SensorModel(lab.BEARING_BOUND_RAD, lab.RANGE_BOUND_M, clutter=True, all_markers_detected=True)] * 3


def exactly_inside(poly: ConvexPolygon, x: float, y: float) -> bool:
    """Point in a counter-clockwise convex polygon, decided with Fractions on the float vertices."""
    pts = [(Fraction(a), Fraction(b)) for a, b in poly.points]
    px, py = Fraction(x), Fraction(y)
    return len(pts) >= 3 and all((bx - ax) * (py - ay) - (by - ay) * (px - ax) >= 0
                                 for (ax, ay), (bx, by) in zip(pts, pts[1:] + pts[:1], strict=True))  # fmt: skip


def scans(marker, rng, fooled=(), clutter=1):
    out = {}
    for i, pose in enumerate(lab.LIDAR_POSES):
        dets = [] if i in fooled else [detect(pose, marker, lab.BEARING_BOUND_RAD, lab.RANGE_BOUND_M, rng)]
        for _ in range(clutter):  # chair legs and people
            leg = rng.uniform(-2.5, 2.5, 2)
            dets.append(detect(pose, leg, 0.0, 0.0, rng))
        out[i] = dets
    return out


@settings(max_examples=15)
@given(st.floats(-1.5, 1.5), st.floats(-2.0, 1.0), st.integers(0, 2**31 - 1), st.sampled_from([(), (0,), (2,)]))
def test_marker_inside_the_restart_set(x, y, seed, fooled):
    rng = np.random.default_rng(seed)
    marker = (x, y)
    hull = global_marker_set(lab.sensor_states(), MODELS, scans(marker, rng, fooled), lab.field(), q=len(fooled) or 0)
    assert exactly_inside(hull, *marker)


def test_restart_set_is_small_and_q_is_needed_for_a_fooled_lidar():
    rng = np.random.default_rng(3)
    marker = (0.2, -0.6)
    data = scans(marker, rng, fooled=(1,), clutter=0)
    data[1] = [Detection(0.3, 1.5)]  # lidar 1 sees only a leg
    assert global_marker_set(lab.sensor_states(), MODELS, data, lab.field(), q=0).is_empty
    hull = global_marker_set(lab.sensor_states(), MODELS, data, lab.field(), q=1)
    assert exactly_inside(hull, *marker)
    assert hull.area < 0.05 * lab.field().area


def test_older_scans_are_widened_by_the_displacement():
    rng = np.random.default_rng(5)
    then, now = (0.1, -0.5), (0.1 + 0.05, -0.5)  # moved 5 cm since the scans
    data = scans(then, rng, clutter=0)
    hull = global_marker_set(lab.sensor_states(), MODELS, data, lab.field(), q=0, displacement_m={0: 0.06, 1: 0.06,
                                                                                                    2: 0.06})
    assert exactly_inside(hull, *now)
    assert math.isfinite(hull.area)

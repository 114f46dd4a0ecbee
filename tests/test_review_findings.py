"""Counterexamples from the adversarial review of the geometry and the localizer (issue 9).

Each test is one concrete input, decided exactly (fractions.Fraction on the float vertices;
mpmath at 60 digits for angles and curves). Each failed on the code under review and passes
since its fix (docs/soundness.md says which).
"""


import math
from dataclasses import replace
from fractions import Fraction

import mpmath

from hilloc.config import load_calibration, load_hardware
from hilloc.geometry import Arc, ConvexPolygon
from hilloc.live.pipeline import LabPipeline
from hilloc.perception.bar_detector import BarDetection

import exact_oracle as exact

_MP = mpmath.mp.clone()
_MP.dps = 60


def _in_exact_sector(point, centre, r_min, r_max, arc):
    """Whether the float point lies in the exact annular sector (60 digits)."""
    dx, dy = _MP.mpf(point[0]) - _MP.mpf(centre[0]), _MP.mpf(point[1]) - _MP.mpf(centre[1])
    r = _MP.sqrt(dx * dx + dy * dy)
    offset = _MP.atan2(dy, dx) - _MP.mpf(arc.start)
    return _MP.mpf(r_min) <= r <= _MP.mpf(r_max) and 0 <= offset <= _MP.mpf(arc.width)


def test_annular_sector_far_from_the_origin_misses_its_inner_corner():
    """annular_sector at 1.1e7 m with r_min / r_max = 1e-5 leaves a point of the exact sector
    (at r = 1.00000007e-3, 9.6e-7 rad into the arc) 7.4e-10 m outside the polygon."""
    centre = (-9039377.763330596, -6002921.194407176)
    arc = Arc(start=2.422355702250478, width=1.0000000069844896e-06)
    point = (-9039377.764082905, -6002921.193748366)
    assert _in_exact_sector(point, centre, 0.001, 100.0, arc)
    poly = ConvexPolygon.annular_sector(centre, 0.001, 100.0, arc)
    assert exact.contains(poly, point)


def test_arc_intersection_drops_a_shared_angle_after_the_seam():
    """Arc(3, w).intersection(Arc(-2.5000000000000004, 0.1)) is None although the exact arcs
    share the 8.8e-17 rad before theta = 3 + w (the float offset b - a + TWO_PI rounds up
    past w by 2e-16)."""
    a, w, b = 3.0, 0.7831853071795861, -2.5000000000000004
    shared = _MP.mpf(a) + _MP.mpf(w) - _MP.mpf(b) - 2 * _MP.pi  # theta - b, reduced once
    assert 0 <= shared <= 0.1  # theta = a + w ends the first arc and lies in the second
    assert Arc(a, w).intersection(Arc(b, 0.1)) is not None


def test_simplify_outer_raises_on_a_polygon_with_a_subnormal_edge():
    """simplify_outer on a valid strictly convex pentagon whose left edge is 5e-324 m long:
    _line_meet divides by a subnormal denominator, t overflows to inf, the meeting point
    is (nan, -inf) and orient raises ValueError('cannot convert NaN to integer ratio')."""
    pentagon = ConvexPolygon([(-2.0, 0.0), (0.0, -2.0), (2.0, 0.0), (0.0, 2.0), (-2.0, 5e-324)])
    assert exact.is_strictly_convex_ccw(pentagon) and len(pentagon) == 5
    capped = pentagon.simplify_outer(4)
    assert exact.contains_all(capped, pentagon.points)


def test_clock_offsets_rounded_to_nearest_shorten_the_prediction():
    """Two lidars with clock offsets -34 ms and +34 ms, scans at t = 2e7 s (monotonic clock,
    231 days up) 0.1 s apart: fl(t - offset) rounds the gap 0.99 ulp (3.7e-9 s) short, the
    set grows by v_max times the short gap, and with v_max = 5 m/s the marker, moving at
    v_max (1 - 1e-9), ends 1.47e-8 m outside its set with ok=True."""
    hardware = load_hardware("hardware/lab.toml")
    calibration = load_calibration("calibration/lab.toml", hardware)
    first, second = calibration.lidar("lidar1"), calibration.lidar("lidar2")
    exact_lidar = replace(first, x_m=0.0, y_m=0.0, heading_rad=0.0, position_uncertainty_m=0.0,
                          heading_uncertainty_rad=0.0, bearing_bound_rad=0.0, range_bound_m=0.0,
                          clock_offset_s=-0.034)  # fmt: skip
    loose_lidar = replace(second, position_uncertainty_m=0.0, heading_uncertainty_rad=0.0,
                          bearing_bound_rad=0.05, range_bound_m=0.05, clock_offset_s=0.034)  # fmt: skip
    v_max = 5.0
    calibration = replace(calibration, max_speed_mps=v_max,
                          lidars=(exact_lidar, loose_lidar) + calibration.lidars[2:])  # fmt: skip
    t1, t2 = 2e7, 2e7 + 0.1  # lidar clocks
    gap = (Fraction(t2) - Fraction(0.034)) - (Fraction(t1) - Fraction(-0.034))  # OptiTrack seconds
    start = (1.0, 0.0)  # seen by lidar1 from (0, 0) at heading 0: bearing 0, range 1, no noise
    moved = v_max * float(gap) * (1 - 1e-9)
    end = (1.0 + moved * math.cos(math.pi / 8), moved * math.sin(math.pi / 8))  # an apothem of the 8-gon
    assert (Fraction(end[0]) - 1) ** 2 + Fraction(end[1]) ** 2 <= (v_max * gap) ** 2
    bearing = math.atan2(end[1] - loose_lidar.y_m, end[0] - loose_lidar.x_m) - loose_lidar.heading_rad
    distance = math.hypot(end[0] - loose_lidar.x_m, end[1] - loose_lidar.y_m)
    dx, dy = _MP.mpf(end[0]) - _MP.mpf(loose_lidar.x_m), _MP.mpf(end[1]) - _MP.mpf(loose_lidar.y_m)
    assert abs(_MP.atan2(dy, dx) - _MP.mpf(loose_lidar.heading_rad) - _MP.mpf(bearing)) <= 0.05
    assert abs(_MP.sqrt(dx * dx + dy * dy) - _MP.mpf(distance)) <= 0.05
    pipeline = LabPipeline(hardware, calibration)
    first_step = pipeline.fold("lidar1", [BarDetection("lidar1", 0.0, 1.0, t1, 5)])
    assert first_step.status.ok and exact.contains(first_step.state.markers[0], start)
    second_step = pipeline.fold("lidar2", [BarDetection("lidar2", bearing, distance, t2, 5)])
    assert second_step.status.ok
    assert exact.contains(second_step.state.markers[0], end)

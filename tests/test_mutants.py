"""Tests that kill the mutants the mutation run left alive (``benchmarks/mutation.md``).

Each test names the mutant it kills; containment is decided exactly (``exact_oracle``:
rationals on the float vertices, mpmath at 60 digits for transcendental values), never with
a float tolerance. The survivors that no test can kill are justified in ``docs/mutation.md``.
"""

import math
from dataclasses import replace
from fractions import Fraction

import mpmath
import pytest

from hilloc.config import load_calibration, load_hardware
from hilloc.estimators import Detection
from hilloc.geometry import ConvexPolygon, Interval
from hilloc.geometry import interval as iv
from hilloc.live.pipeline import LabPipeline
from hilloc.perception.bar_detector import BarDetection

import exact_oracle as exact

MP = mpmath.mp.clone()
MP.dps = 60


# ----- interval --------------------------------------------------------------------------------
@pytest.mark.parametrize("x", [0.1, 0.5, 1.0, 2.0, -0.7, 3.0, 100.0])
def test_cos_and_sin_of_a_point_contain_the_exact_values(x):
    """Kills ``_LIBM_ULPS = 0``: libm's float cos(x) is a rounding of an irrational number, so
    the point interval [cos(x), cos(x)] misses it; the widening by ulps must hold it."""
    for func, exact_value in ((iv.cos, MP.cos(MP.mpf(x))), (iv.sin, MP.sin(MP.mpf(x)))):
        got = func(Interval.point(x))
        assert MP.mpf(got.lo) <= exact_value <= MP.mpf(got.hi), (func.__name__, x, got)


# ----- polygon -------------------------------------------------------------------------------
def test_a_vertex_on_the_clipping_line_survives_the_clip():
    """Kills ``tol = 0`` in ``ConvexPolygon.intersection``. The triangle touches the other's
    edge (0, 0)->(3, 1) at one vertex, exactly on the line (x = 3y in rationals), and is
    otherwise outside it; the float distance of that vertex comes out -8.7e-19. Without the
    clip tolerance every vertex is "outside", the clip returns the empty set, and the exact
    intersection (that vertex) is lost. The crossing points' exact nudges cannot help here:
    no edge crosses the line."""
    v = (23757 * 2.0**-20, 7919 * 2.0**-20)
    assert Fraction(v[0]) == 3 * Fraction(v[1])
    touching = ConvexPolygon([v, (v[0] + 1.0, v[1] - 1.0), (v[0], v[1] - 1.0)])
    other = ConvexPolygon([(0.0, 0.0), (3.0, 1.0), (-5.0, 10.0)])
    assert exact.intersection_vertices(touching, other)  # the exact intersection is not empty
    assert exact.contains_all(touching & other, exact.intersection_vertices(touching, other))
    assert exact.contains(touching & other, v)


def test_a_disk_in_subnormal_coordinates_is_circumscribed():
    """Kills ``GUARD = 0``: at coordinates ~1e-323 the relative part of the guard underflows
    to 0 and the vertices round by up to half their spacing, so only the absolute guard keeps
    the boundary point (8, 6) (in units of the least subnormal, on the exact circle of
    radius 10) inside."""
    unit = 5e-324
    disk = ConvexPolygon.disk((0.0, 0.0), 10 * unit)
    for x, y in ((8, 6), (6, 8), (-8, 6), (-6, -8), (10, 0), (0, -10)):
        assert exact.contains(disk, (x * unit, y * unit)), (x, y)


# ----- the late fold of the live pipeline ------------------------------------------------------
@pytest.fixture(scope="module")
def tight_lab():
    """The lab with tight bounds and well-known lidar poses: a marker set a few mm wide, far
    smaller than the 5 cm the robot drives in the lag of the late detection."""
    hardware = load_hardware("hardware/lab.toml")
    calibration = load_calibration("calibration/lab.toml", hardware)
    lidars = tuple(replace(c, bearing_bound_rad=math.radians(0.05), range_bound_m=0.002,
                           position_uncertainty_m=1e-4, heading_uncertainty_rad=math.radians(0.01))
                   for c in calibration.lidars)  # fmt: skip
    return hardware, replace(calibration, lidars=lidars)


def noiseless_detection(calibration, lidar_id, xy, t):
    c = calibration.lidar(lidar_id)
    dx, dy = xy[0] - c.x_m, xy[1] - c.y_m
    d = Detection(math.remainder(math.atan2(dy, dx) - c.heading_rad, 2 * math.pi), math.hypot(dx, dy))
    return BarDetection(lidar_id, d.bearing_rad, d.range_m, t, 5)


def test_a_late_detection_is_folded_in_at_its_own_time(tight_lab):
    """Kills deleting either ``predict(late_by)`` of ``LabPipeline._late_update``. The robot
    drives at v_max along lidar1's line of sight; the sets are pinned at t = 0.5 s, then
    lidar1's detection from t = 0 arrives (late by 0.5 s, 5 cm of motion). Without the first
    growth the old detection is intersected with the current set (empty: the robot was 5 cm
    away); without the second, the set where the robot was then is intersected with where it
    is now (empty again). Either mutant reports a violated bound where none is."""
    hardware, calibration = tight_lab
    v = calibration.max_speed_mps
    c = calibration.lidar("lidar1")
    direction = (math.cos(c.heading_rad), math.sin(c.heading_rad))

    def truth(t):
        return (c.x_m + (1.2 + v * t) * direction[0], c.y_m + (1.2 + v * t) * direction[1])

    pipeline = LabPipeline(hardware, calibration)
    for t in (0.0, 0.5):
        for lidar in ("lidar1", "lidar2", "lidar3"):
            result = pipeline.fold(lidar, [noiseless_detection(calibration, lidar, truth(t), t)])
            assert result.status.ok, result.status
    assert result.late_by_s == 0.0 and exact.contains(result.state.markers[0], truth(0.5))
    late = pipeline.fold("lidar1", [noiseless_detection(calibration, "lidar1", truth(0.0), 0.0)])
    assert late.late_by_s == 0.5
    assert late.status.ok and not late.reinitialized, late.status
    assert pipeline.late_updates == 1
    assert exact.contains(late.state.markers[0], truth(0.5))

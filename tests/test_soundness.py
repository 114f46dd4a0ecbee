"""The promise, decided exactly: with every noise inside its bound, ``update`` returns ok and
the truth is inside every set (``exact_oracle``: rationals on the float vertices).

Regression tests reproduce the holes of issue 9 through the public API; the property tests
draw the adversarial corners next to random cases: sensors inside or on the marker set,
coincident centroids, bearings at +-pi, ranges near 0, coordinates up to 1e7 m, sets
down to 1e-9 m, several detections per update with clutter, detections at spread times.
"""

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hilloc.config import load_calibration, load_hardware
from hilloc.estimators import (
    Detection,
    LocalizerConfig,
    OmnidirectionalMotion,
    RobotGeometry,
    SensorModel,
    SensorState,
    SetTheoreticLocalizer,
)
from hilloc.geometry import Arc, ConvexPolygon
from hilloc.live.pipeline import LabPipeline
from hilloc.perception.bar_detector import BarDetection

import exact_oracle as exact

_MARGIN = 1.0 - 1e-9  # noise drawn inside its bound by far more than the generator's rounding


def measure(sensor_xy, sensor_heading, marker_xy, e_a, e_r, rng, mode="uniform"):
    """A detection of the marker with noise inside the bounds (extreme: at +-bound * margin)."""
    dx, dy = marker_xy[0] - sensor_xy[0], marker_xy[1] - sensor_xy[1]
    if mode == "extreme":
        na, nr = rng.choice([-1.0, 1.0]) * e_a * _MARGIN, rng.choice([-1.0, 1.0]) * e_r * _MARGIN
    else:
        na, nr = rng.uniform(-1, 1) * e_a * _MARGIN, rng.uniform(-1, 1) * e_r * _MARGIN
    bearing = math.remainder(math.atan2(dy, dx) - sensor_heading + na, 2 * math.pi)
    return Detection(bearing, max(0.0, math.hypot(dx, dy) + nr))


def assert_truth_inside(loc, markers_xy, sensors_xy=(), sensor_headings=()):
    state = loc.state
    for j, m in enumerate(markers_xy):
        assert exact.contains(state.markers[j], m), f"marker {j} at {m} left its set {state.markers[j]}"
        assert exact.is_strictly_convex_ccw(state.markers[j])
    for i, (p, h) in enumerate(zip(sensors_xy, sensor_headings, strict=True)):
        assert exact.contains(state.sensors[i].position, p), f"sensor {i} left its position set"
        assert exact.angle_in_arc(h, state.sensors[i].heading), f"sensor {i} heading left its arc"


# ----- the holes of issue 9, through the public API ----------------------------------------
def test_rigid_refinement_with_a_near_half_turn_arc():
    """Hole 1 through the public API: the difference of the two marker sets passes ~1 nm from
    the origin, so the rigid-distance arc is about pi wide. (This configuration passed on the
    old code too; the defect itself is reproduced at the polygon level, in
    ``test_polygon.py::test_minkowski_starts_at_the_lowest_vertex``.)"""
    a_true, b_true = (0.0, 0.0005), (math.sqrt(1 - 1e-6), 0.0015)
    geometry = RobotGeometry(((0.0, 0.0), (math.dist(a_true, b_true), 0.0)), 0.05)
    markers = [ConvexPolygon.box(0.0, 0.0, 1.0, 1e-3), ConvexPolygon.box(0.0, 1e-3 + 3e-9, 1.0, 3e-3)]
    lidar = (0.5, -2.0)
    sensors = [SensorState(ConvexPolygon([lidar]), Arc.around(0.0, 0.0))]
    model = SensorModel(math.radians(1.0), 0.01)
    loc = SetTheoreticLocalizer(markers, sensors, [model], geometry, OmnidirectionalMotion(0.0))
    det = measure(lidar, 0.0, a_true, model.bearing_bound_rad, model.range_bound_m, np.random.default_rng(0))
    status = loc.update({0: [det]})
    assert status.ok, status
    assert_truth_inside(loc, [a_true, b_true])


def test_point_sensor_at_the_centre_of_the_field():
    """Hole 3: the field's vertex centroid is the sensor, and no vertex lies down-left of it,
    so every relative angle came out as atan2(+-0, +0) = 0: a 5.7e-11 rad arc."""
    field = ConvexPolygon([(1.0, 1.0), (-2.0, 0.0), (1.0, -1.0)])
    sensors = [SensorState(ConvexPolygon([(0.0, 0.0)]), Arc.around(0.3, 0.01))]
    model = SensorModel(math.radians(1.0), 0.01)
    loc = SetTheoreticLocalizer([field], sensors, [model], RobotGeometry(((0.0, 0.0),), 0.1),
                                OmnidirectionalMotion(0.1))  # fmt: skip
    truth = (-1.2, 0.1)
    status = loc.update({0: [measure((0.0, 0.0), 0.3, truth, model.bearing_bound_rad, 0.01, np.random.default_rng(1))]})
    assert status.ok, status
    assert_truth_inside(loc, [truth], [(0.0, 0.0)], [0.3])


@pytest.fixture(scope="module")
def tight_lab():
    """The lab with tight bounds and well-known lidar poses, so that a 1 cm error shows."""
    hardware = load_hardware("hardware/lab.toml")
    calibration = load_calibration("calibration/lab.toml", hardware)
    lidars = tuple(replace(c, bearing_bound_rad=math.radians(0.05), range_bound_m=0.002,
                           position_uncertainty_m=1e-4, heading_uncertainty_rad=math.radians(0.01))
                   for c in calibration.lidars)  # fmt: skip
    return hardware, replace(calibration, lidars=lidars)


def detection_of(calibration, lidar_id, xy, t, rng):
    c = calibration.lidar(lidar_id)
    d = measure((c.x_m, c.y_m), c.heading_rad, xy, c.bearing_bound_rad, c.range_bound_m, rng)
    return BarDetection(lidar_id, d.bearing_rad, d.range_m, t, 5)


def test_detections_of_one_scan_at_spread_times(tight_lab):
    """Hole 2: the bar seen at t = 0 and clutter 0.17 s later in the same scan; the robot
    drives at v_max along lidar1's line of sight. The sets used to be updated at the mean
    time (0.085 s) with the bar's measurement from t = 0."""
    hardware, calibration = tight_lab
    v = calibration.max_speed_mps
    c = calibration.lidar("lidar1")
    direction = (math.cos(c.heading_rad), math.sin(c.heading_rad))
    start = (c.x_m + 1.5 * direction[0], c.y_m + 1.5 * direction[1])

    def truth(t):
        return (start[0] + v * t * direction[0], start[1] + v * t * direction[1])

    rng = np.random.default_rng(2)
    pipeline = LabPipeline(hardware, calibration)
    # First pin the marker down from all three lidars at t = -0.2.
    for lidar in ("lidar1", "lidar2", "lidar3"):
        pipeline.fold(lidar, [detection_of(calibration, lidar, truth(-0.2), -0.2, rng)])
    clutter = BarDetection("lidar1", 0.8, 1.0, 0.17, 5)
    result = pipeline.fold("lidar1", [detection_of(calibration, "lidar1", truth(0.0), 0.0, rng), clutter])
    assert result.status.ok, result.status
    assert exact.contains(result.state.markers[0], truth(result.time_s)), (result.time_s, result.state.markers[0])


# ----- properties ----------------------------------------------------------------------------
@st.composite
def scenes(draw):
    """A marker, 1-3 sensors and their sets, anywhere up to 1e7 m, with the adversarial
    corners: sensors inside or on the marker set, coincident centroids, tiny sets, a marker
    at range ~0 or at bearing +-pi."""
    offset = draw(st.sampled_from([0.0, 0.0, 5.0, 1e4, 1e7, -1e7]))
    origin = (offset, -0.5 * offset)
    unit = st.floats(-1, 1, allow_nan=False)
    marker = (origin[0] + 3 * draw(unit), origin[1] + 3 * draw(unit))
    n = draw(st.integers(1, 3))
    kind = draw(st.sampled_from(["random", "inside", "centred", "near", "behind"]))
    sensors = []
    for _ in range(n):
        heading = draw(st.floats(-math.pi, math.pi))
        if kind == "inside":
            xy = (marker[0] + 0.5 * draw(unit), marker[1] + 0.5 * draw(unit))
        elif kind == "near":
            d = draw(st.sampled_from([1e-9, 1e-6, 1e-3]))
            xy = (marker[0] + d, marker[1])
        else:
            xy = (origin[0] + 6 * draw(unit), origin[1] + 6 * draw(unit))
        if kind == "behind":  # the marker straight behind the sensor's heading: bearing at +-pi
            heading = math.atan2(marker[1] - xy[1], marker[0] - xy[0]) + math.pi
        sensors.append((xy, heading))
    field_half = draw(st.sampled_from([4.0, 10.0]))
    if kind == "centred":
        sensors[0] = ((marker[0] + 0.1, marker[1] - 0.1), sensors[0][1])
        field_centre = sensors[0][0]
    else:
        field_centre = origin
    field = ConvexPolygon.box(field_centre[0] - field_half, field_centre[1] - field_half,
                              field_centre[0] + field_half, field_centre[1] + field_half)  # fmt: skip
    position_u = draw(st.sampled_from([0.0, 1e-9, 1e-3, 0.05]))
    heading_u = draw(st.sampled_from([0.0, 1e-9, 0.01]))
    e_a = draw(st.sampled_from([0.0, 1e-6, math.radians(0.5), math.radians(5)]))
    e_r = draw(st.sampled_from([None, 0.0, 1e-9, 0.002, 0.05]))
    clutter = draw(st.booleans())
    return marker, sensors, field, position_u, heading_u, e_a, e_r, clutter


def localizer_for(field, sensors, position_u, heading_u, e_a, e_r, clutter, v_max=0.0):
    states, models = [], []
    for (x, y), h in sensors:
        box = ConvexPolygon([(x, y)]) if position_u == 0 else ConvexPolygon.box(
            x - position_u, y - position_u, x + position_u, y + position_u)  # fmt: skip
        states.append(SensorState(box, Arc.around(h, heading_u)))
        models.append(SensorModel(e_a, e_r, clutter=clutter, all_markers_detected=clutter))
    return SetTheoreticLocalizer([field], states, models, RobotGeometry(((0.0, 0.0),), 0.1),
                                 OmnidirectionalMotion(v_max), config=LocalizerConfig(max_vertices=16))  # fmt: skip


@settings(max_examples=exact.examples(200))
@given(scenes(), st.sampled_from(["uniform", "extreme"]), st.integers(0, 2**31))
def test_one_update_keeps_the_truth(scene, mode, seed):
    marker, sensors, field, position_u, heading_u, e_a, e_r, clutter = scene
    rng = np.random.default_rng(seed)
    loc = localizer_for(field, sensors, position_u, heading_u, e_a, e_r, clutter)
    detections = {}
    for i, (xy, h) in enumerate(sensors):
        d = measure(xy, h, marker, e_a, e_r or 0.0, rng, mode)
        dets = [d if e_r is not None else Detection(d.bearing_rad)]
        if clutter:
            dets.append(Detection(float(rng.uniform(-math.pi, math.pi)), float(rng.uniform(0, 5)) if e_r is not None
                                  else None))  # fmt: skip
        detections[i] = dets
    status = loc.update(detections)
    assert status.ok, status
    assert_truth_inside(loc, [marker], [xy for xy, _ in sensors], [h for _, h in sensors])


@settings(max_examples=exact.examples(200))
@given(st.sampled_from([0.0, 1e4, 1e7]), st.integers(0, 2**31), st.sampled_from(["uniform", "extreme"]))
def test_spread_detection_times_keep_the_truth(offset, seed, mode):
    """Several detections per update at spread times (bar and clutter), used at the newest
    time with their motion slack; the robot drives at v_max."""
    rng = np.random.default_rng(seed)
    v_max = 0.1
    corners = ((-3, -3), (3, -3), (0, 3))
    sensors = [((offset + x, offset + y), float(rng.uniform(-math.pi, math.pi))) for x, y in corners]
    field = ConvexPolygon.box(offset - 4, offset - 4, offset + 4, offset + 4)
    e_a, e_r = math.radians(0.2), 0.005
    loc = localizer_for(field, sensors, 1e-3, 1e-3, e_a, e_r, True, v_max)
    position = np.array([offset + rng.uniform(-1, 1), offset + rng.uniform(-1, 1)])
    heading = rng.uniform(-math.pi, math.pi)
    t = 0.0
    for k in range(12):
        i = k % 3
        spread = float(rng.uniform(0, 0.18))
        t_bar = t + float(rng.uniform(0, spread))
        t_new = t + spread
        bar_xy = position + v_max * _MARGIN * (t_bar - t) * np.array([math.cos(heading), math.sin(heading)])
        new_xy = position + v_max * _MARGIN * (t_new - t) * np.array([math.cos(heading), math.sin(heading)])
        loc.predict(t_new - t)
        bar = measure(sensors[i][0], sensors[i][1], tuple(bar_xy), e_a, e_r, rng, mode)
        slack = math.nextafter(v_max * (t_new - t_bar), math.inf)
        dets = [replace(bar, motion_slack_m=slack), Detection(float(rng.uniform(-3, 3)), float(rng.uniform(0, 6)))]
        status = loc.update({i: dets})
        assert status.ok, (k, status)
        assert exact.contains(loc.state.markers[0], tuple(new_xy)), k
        position, t = new_xy, t_new
        heading += float(rng.uniform(-1, 1))


@settings(max_examples=10, deadline=None)
@given(st.sampled_from([0.0, 1e7]), st.integers(0, 2**31))
def test_a_thousand_steps_without_growth_stay_sound(offset, seed):
    """v_max = 0 and dt = 0: nothing grows, so any inward rounding would accumulate."""
    rng = np.random.default_rng(seed)
    sensors = [((offset - 2, offset - 2), 0.7), ((offset + 2, offset - 2), 2.3), ((offset, offset + 2), -1.6)]
    field = ConvexPolygon.box(offset - 3, offset - 3, offset + 3, offset + 3)
    e_a, e_r = math.radians(0.5), 0.01
    loc = localizer_for(field, sensors, 1e-3, 1e-3, e_a, e_r, False, 0.0)
    marker = (offset + float(rng.uniform(-1, 1)), offset + float(rng.uniform(-1, 1)))
    for k in range(1000):
        i = k % 3
        loc.predict(0.0)
        status = loc.update({i: [measure(sensors[i][0], sensors[i][1], marker, e_a, e_r, rng, "extreme")]})
        assert status.ok, (k, status)
        if k % 50 == 0 or k == 999:
            assert_truth_inside(loc, [marker], [xy for xy, _ in sensors], [h for _, h in sensors])

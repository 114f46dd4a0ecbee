"""The guarantee: with every noise inside its bound, the truth is inside every set at every step."""

import math

import numpy as np
import pytest
from hypothesis import Phase, given, settings
from hypothesis import strategies as st

from hilloc.estimators import (
    BicycleMotion,
    Detection,
    LocalizerConfig,
    OmnidirectionalMotion,
    RobotGeometry,
    SensorModel,
    SetTheoreticLocalizer,
)
from hilloc.geometry import Arc, ConvexPolygon
from hilloc.simulation import lab
from hilloc.simulation.vehicle import VehicleScenario, car_geometry, ring_of_sensors
from hilloc.simulation.world import Pose2D, bicycle_step, detect, omni_walk

import exact_oracle as exact

noise_modes = st.sampled_from(["uniform", "extreme"])
seeds = st.integers(0, 2**32 - 1)


def perturbed_lab_poses(rng):
    """True lidar poses anywhere inside the sets the localizer is given."""
    u, h = lab.POSITION_UNCERTAINTY_M, lab.HEADING_UNCERTAINTY_RAD
    return tuple(
        Pose2D(p.x + rng.uniform(-u, u), p.y + rng.uniform(-u, u), p.heading + rng.uniform(-h, h))
        for p in lab.LIDAR_POSES
    )


def assert_sensors_contained(state, true_poses):
    for i, (s, p) in enumerate(zip(state.sensors, true_poses, strict=True)):
        assert s.position.contains((p.x, p.y)), f"sensor {i} position left its set"
        assert exact.angle_in_arc(p.heading, s.heading), f"sensor {i} heading left its set"


def run_lab(seed, noise, steps=200, range_bounds=(lab.RANGE_BOUND_M,) * 3, config=None, all_lidars=False):
    rng = np.random.default_rng(seed)
    true_poses = perturbed_lab_poses(rng)
    loc = lab.localizer(range_bounds_m=range_bounds, config=config)
    path = omni_walk((0.15, -0.65), steps, lab.SCAN_PERIOD_S, lab.MAX_SPEED_MPS, lab.DRIVE_REGION, rng)
    areas = []
    for k in range(1, steps + 1):
        loc.predict(lab.SCAN_PERIOD_S)
        lidars = range(3) if all_lidars else [k % 3]
        dets = {i: [detect(true_poses[i], path[k], lab.BEARING_BOUND_RAD, range_bounds[i], rng, noise)] for i in lidars}
        status = loc.update(dets)
        assert status.ok, f"step {k}: {status}"
        state = loc.state
        assert state.markers[0].contains(path[k]), f"step {k}: marker left P_1"
        assert state.body.contains_disk(path[k], lab.ROBOT_RADIUS_M), f"step {k}: robot disk left P_xy"
        assert_sensors_contained(state, true_poses)
        areas.append(state.markers[0].area)
    return areas


@settings(max_examples=6)
@given(seeds, noise_modes)
def test_lab_angle_and_range_contains_truth_every_step(seed, noise):
    run_lab(seed, noise)


@settings(max_examples=4)
@given(seeds, noise_modes)
def test_lab_angle_only_contains_truth_every_step(seed, noise):
    areas = run_lab(seed, noise, range_bounds=(None, None, None), all_lidars=True)
    assert max(areas[10:]) < 0.5  # triangulation from bearings alone still localizes


@settings(max_examples=3)
@given(seeds, noise_modes)
def test_lab_with_sensor_sets_held_fixed(seed, noise):
    run_lab(seed, noise, config=LocalizerConfig(update_sensors=False))


def test_lab_tightness_meets_the_target():
    """Paper's lab geometry: from the whole 6 m x 6 m field, the marker set is below 0.05 m^2
    after 10 updates and stays below while the robot moves at up to v_max."""
    for seed, noise in [(0, "uniform"), (1, "extreme"), (2, "uniform")]:
        areas = run_lab(seed, noise, steps=200)
        assert max(areas[9:]) < 0.05, (seed, noise, max(areas[9:]))


CIRCLE_STEER = math.atan(2.1 / 6.0)


def run_vehicle(seed, noise, steps, sensors=6, config=None):
    scenario = VehicleScenario(
        ring_of_sensors(sensors, (0.0, 0.0), 14.0), car_geometry(), Pose2D(0.0, -6.0, 0.0), noise=noise, seed=seed
    )
    loc = scenario.localizer(config)
    pairs = []
    for k in range(steps):
        control = scenario.step(2.0, CIRCLE_STEER)  # a 6 m circle inside the ring of sensors
        loc.predict(scenario.dt_s, control)
        status = loc.update(scenario.detections())
        assert status.ok, f"step {k}: {status}"
        state = loc.state
        for j, m in enumerate(scenario.markers()):
            assert state.markers[j].contains(m), f"step {k}: marker {j} left its set"
        assert state.body.contains_points(np.array(scenario.markers())).all()
        assert exact.angle_in_arc(scenario.pose.heading, state.heading), f"step {k}: heading left P_theta"
        assert_sensors_contained(state, scenario.true_sensors)
        pairs.append(status.candidate_pairs)
    return loc, pairs


@settings(max_examples=2, phases=[Phase.explicit, Phase.generate])
@given(seeds, noise_modes)
def test_vehicle_latent_correspondence_contains_truth(seed, noise):
    """Four identical corner markers, bicycle kinematics, shuffled detections, uncertain sensors."""
    loc, _ = run_vehicle(seed, noise, steps=200)
    state = loc.state
    assert state.heading.width < math.radians(10)
    assert max(p.area for p in state.markers) < 0.5


@st.composite
def bicycle_cases(draw):
    offsets = tuple((draw(st.floats(-3, 4)), draw(st.floats(-1, 1))) for _ in range(draw(st.integers(1, 4))))
    heading = draw(st.floats(-4, 4))
    heading_half = draw(st.floats(0, 0.3))
    v_hat = draw(st.floats(-3, 5))
    delta_hat = draw(st.floats(-0.6, 0.6))
    t_v, t_d, t_h = draw(st.floats(-1, 1)), draw(st.floats(-1, 1)), draw(st.floats(-1, 1))
    return offsets, heading, heading_half, v_hat, delta_hat, t_v, t_d, t_h


@given(bicycle_cases())
def test_bicycle_propagation_contains_the_discrete_model(case):
    """Eq. (6) with the exact displacement of eq. (3): any inputs within the bounds, any heading
    in P_theta, and the true marker lands inside P_j(k+1|k)."""
    offsets, heading, heading_half, v_hat, delta_hat, t_v, t_d, t_h = case
    geometry = RobotGeometry(offsets)
    e_v, e_d, dt, wheelbase = 0.2, math.radians(2), 0.5, 2.1
    motion = BicycleMotion(wheelbase, geometry, e_v, e_d)
    true_heading = heading + t_h * heading_half
    pose = Pose2D(1.0, -2.0, true_heading)
    markers = tuple(ConvexPolygon.box(x - 0.1, y - 0.1, x + 0.1, y + 0.1) for x, y in (pose.point(m) for m in offsets))
    moved, arc = motion.propagate(markers, Arc.around(heading, heading_half), dt, (v_hat, delta_hat))
    after = bicycle_step(pose, v_hat + t_v * e_v, delta_hat + t_d * e_d, dt, wheelbase)
    # The true marker moved by exactly the displacement; the set grew by the displacement box.
    assert len(moved) == len(offsets)
    for p, m in zip(moved, offsets, strict=True):
        # The true marker was inside the old set; the new set must contain where it moved (exactly).
        assert p.contains(after.point(m)), m
    assert exact.angle_in_arc(after.heading, arc)


def test_first_order_kinematics_would_miss_the_discrete_model():
    """Why BicycleMotion does not use eq. (4) as printed: its first-order displacement differs
    from what eq. (3) does to a car corner by centimetres."""
    wheelbase, dt, v, delta = 2.1, 0.5, 2.0, math.radians(30)
    m = (3.05, 0.9)
    pose = Pose2D(0.0, 0.0, 0.0)
    after = bicycle_step(pose, v, delta, dt, wheelbase)
    exact = np.subtract(after.point(m), pose.point(m))
    omega = v * math.sin(delta) / wheelbase
    first_order = np.array([v * math.cos(delta) - omega * m[1], omega * m[0]]) * dt
    assert np.hypot(*(exact - first_order)) > 0.02


def test_injected_bound_violation_reports_the_empty_set():
    """A range three bounds off: an empty set named in the status, no exception, state kept."""
    loc = lab.localizer()
    truth = (0.15, -0.65)
    for k in range(12):
        i = k % 3
        loc.predict(lab.SCAN_PERIOD_S)
        assert loc.update(
            {
                i: [
                    detect(
                        lab.LIDAR_POSES[i],
                        truth,
                        lab.BEARING_BOUND_RAD,
                        lab.RANGE_BOUND_M,
                        np.random.default_rng(k),
                        "uniform",
                    )
                ]
            }
        ).ok
    before = loc.state
    p = lab.LIDAR_POSES[0]
    true_range = math.hypot(truth[0] - p.x, truth[1] - p.y)
    bearing = math.atan2(truth[1] - p.y, truth[0] - p.x) - p.heading
    status = loc.update({0: [Detection(bearing, true_range + 3 * lab.RANGE_BOUND_M + 0.3)]})
    assert not status.ok
    assert status.emptied is not None and status.cause is not None
    assert "sensor 0" in status.cause or "sensor 0" in status.emptied
    assert loc.state is before


def test_too_many_detections_without_clutter_is_a_violation():
    loc = lab.localizer()
    status = loc.update({0: [Detection(0.1, 1.0), Detection(0.5, 1.0)]})
    assert not status.ok and "correspondence" in status.emptied


def test_clutter_with_the_marker_always_detected():
    """A detector that may report clutter but never misses the bar: the bar's set stays sound."""
    rng = np.random.default_rng(5)
    models = [SensorModel(lab.BEARING_BOUND_RAD, lab.RANGE_BOUND_M, clutter=True, all_markers_detected=True)] * 3
    loc = SetTheoreticLocalizer(
        [lab.field()],
        lab.sensor_states(),
        models,
        RobotGeometry(((0.0, 0.0),), 0.12),
        OmnidirectionalMotion(lab.MAX_SPEED_MPS),
    )
    path = omni_walk((0.15, -0.65), 120, lab.SCAN_PERIOD_S, lab.MAX_SPEED_MPS, lab.DRIVE_REGION, rng)
    for k in range(1, 121):
        i = k % 3
        loc.predict(lab.SCAN_PERIOD_S)
        dets = [detect(lab.LIDAR_POSES[i], path[k], lab.BEARING_BOUND_RAD, lab.RANGE_BOUND_M, rng)]
        dets.append(Detection(float(rng.uniform(-3, 3)), float(rng.uniform(0.3, 3))))  # a chair leg
        rng.shuffle(dets)
        status = loc.update({i: dets})
        assert status.ok
        assert loc.state.markers[0].contains(path[k])
    assert loc.state.markers[0].area < 0.2


def test_many_identical_markers_latent():
    """Eight identical markers on a ring, every detection shuffled: containment at every step,
    and the surviving candidates never exceed n^2 per sensor (no enumeration of 8! matchings)."""
    n = 8
    ring = tuple((0.6 * math.cos(2 * math.pi * k / n), 0.6 * math.sin(2 * math.pi * k / n)) for k in range(n))
    geometry = RobotGeometry(ring)
    sensors_true = ring_of_sensors(4, (0.0, 0.0), 6.0)
    rng = np.random.default_rng(11)
    centre = np.array([0.3, -0.2])
    markers = [
        ConvexPolygon.box(centre[0] + x - 0.15, centre[1] + y - 0.15, centre[0] + x + 0.15, centre[1] + y + 0.15)
        for x, y in ring
    ]
    from hilloc.estimators import SensorState

    sensors = [
        SensorState(ConvexPolygon.box(s.x - 0.01, s.y - 0.01, s.x + 0.01, s.y + 0.01), Arc.around(s.heading, 0.005))
        for s in sensors_true
    ]
    models = [SensorModel(math.radians(0.5), 0.02)] * 4
    loc = SetTheoreticLocalizer(
        markers, sensors, models, geometry, OmnidirectionalMotion(0.05), config=LocalizerConfig(max_iterations=3)
    )
    for k in range(25):
        centre = centre + rng.uniform(-0.035, 0.035, 2)
        loc.predict(1.0)
        truth = [tuple(centre + np.array(m)) for m in ring]
        dets = {}
        for i, s in enumerate(sensors_true):
            seen = [detect(s, t, math.radians(0.5), 0.02, rng) for t in truth]
            rng.shuffle(seen)
            dets[i] = seen
        status = loc.update(dets)
        assert status.ok, status
        assert status.candidate_pairs <= 4 * n * n
        for j, t in enumerate(truth):
            assert loc.state.markers[j].contains(t), f"step {k}: marker {j}"


def test_bad_arguments_are_named():
    loc = lab.localizer()
    with pytest.raises(ValueError, match="dt_s"):
        loc.predict(-0.1)
    with pytest.raises(ValueError, match="sensor 7"):
        loc.update({7: [Detection(0.0, 1.0)]})
    with pytest.raises(ValueError, match="range_m=None"):
        loc.update({0: [Detection(0.0)]})
    with pytest.raises(ValueError, match="control"):
        BicycleMotion(2.1, RobotGeometry(), 0.1, 0.01).propagate((lab.field(),), Arc.around(0, 0.1), 0.5, None)

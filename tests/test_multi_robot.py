"""Several robots, latent correspondence across bodies: every robot's truth stays in its own
set (decided exactly), detections are shuffled and mixed with clutter, the bodies move
independently at their own speeds; broken assumptions are reported, never crash."""

import math
import random

import pytest

from hilloc.estimators import Detection, SensorModel
from hilloc.estimators.multi_robot import Body, MultiRobotTracker
from hilloc.geometry import ConvexPolygon
from hilloc.simulation import lab

from exact_oracle import contains

E_A, E_R = lab.BEARING_BOUND_RAD, lab.RANGE_BOUND_M


def path(centre, half, period_s, phase):
    """A closed path whose speed stays below 2 pi max(half) / period."""
    cx, cy = centre
    ax, ay = half
    w = 2 * math.pi / period_s

    def at(t):
        return cx + ax * math.sin(w * t + phase), cy + ay * math.sin(2 * w * t + phase) / 2

    return at, w * max(ax, ay) * 1.01


def detections(truths, rng, clutter: int, lidar) -> list[Detection]:
    out = []
    for x, y in truths:
        dx, dy = x - lidar.x, y - lidar.y
        bearing = math.atan2(dy, dx) - lidar.heading + rng.uniform(-0.8, 0.8) * E_A
        out.append(Detection(bearing, math.hypot(dx, dy) + rng.uniform(-0.8, 0.8) * E_R))
    for _ in range(clutter):
        out.append(Detection(rng.uniform(-math.pi, math.pi), rng.uniform(0.3, 4.0)))
    rng.shuffle(out)
    return out


def run(n_robots: int, steps: int, seed: int, clutter: int = 1, apart_m: float = 0.9, docks: bool = True):
    """``docks``: each robot starts in a box of its own (+-0.4 m around its start); else all
    start from the whole field, and identical robots cannot be told apart."""
    rng = random.Random(seed)
    paths = [path((-0.6 + apart_m * k, -0.6 + 0.3 * (k % 2)), (0.3, 0.25), 40.0 + 7 * k, k) for k in range(n_robots)]
    bodies = [Body(f"robot{k}", speed, 0.12) for k, (_, speed) in enumerate(paths)]
    models = [SensorModel(E_A, E_R, clutter=True, all_markers_detected=True)] * 3
    starts = [at(0.0) for at, _ in paths]
    initial = [ConvexPolygon.box(x - 0.4, y - 0.4, x + 0.4, y + 0.4) if docks else lab.field() for x, y in starts]
    tracker = MultiRobotTracker(initial, bodies, lab.sensor_states(), models)
    t = 0.0
    for step in range(steps):
        i = step % 3
        t += lab.SCAN_PERIOD_S / 3
        tracker.predict(lab.SCAN_PERIOD_S / 3)
        truths = [at(t) for at, _ in paths]
        status = tracker.update({i: detections(truths, rng, clutter, lab.LIDAR_POSES[i])})
        assert status.ok, status
        for r, truth in enumerate(truths):
            assert contains(tracker.state.markers[r], truth), (step, r)
    return tracker, status, truths


@pytest.mark.parametrize(("n_robots", "seed"), [(1, 0), (2, 1), (3, 2), (4, 3)])
def test_every_robot_stays_in_its_own_set(n_robots, seed):
    tracker, _, _ = run(n_robots, 90, seed)
    areas = [p.area for p in tracker.state.markers]
    assert max(areas) < 0.05, areas  # tracked, not merely contained in the field (36 m2)


def test_far_apart_robots_end_with_one_robot_per_detection():
    _, status, _ = run(3, 60, 5, clutter=0, apart_m=1.5)
    assert all(len(s) == 1 for s in status.survivors[0]), status.survivors


def test_identical_robots_from_identical_priors_stay_ambiguous_but_contained():
    tracker, _, truths = run(2, 60, 7, docks=False)
    for p in tracker.state.markers:  # each set holds both robots: nothing tells them apart
        assert all(contains(p, truth) for truth in truths)


def test_one_robot_hidden_is_reported_and_the_sets_are_kept():
    models = [SensorModel(E_A, E_R, clutter=True, all_markers_detected=True)] * 3
    bodies = [Body("a", 0.1), Body("b", 0.1)]
    tracker = MultiRobotTracker([lab.field()] * 2, bodies, lab.sensor_states(), models)
    before = tracker.state
    status = tracker.update({0: [Detection(0.3, 1.0)]})  # one detection for two robots
    assert not status.ok and "correspondence" in status.emptied and tracker.state == before


def test_bad_arguments_are_errors():
    with pytest.raises(ValueError, match="max_speed_mps"):
        Body("x", -1.0)
    with pytest.raises(ValueError, match="2 initial sets for 1 bodies"):
        MultiRobotTracker([lab.field()] * 2, [Body("x", 0.1)], lab.sensor_states(), [SensorModel(E_A, E_R)] * 3)
    tracker = MultiRobotTracker([lab.field()], [Body("x", 0.1)], lab.sensor_states(), [SensorModel(E_A, E_R)] * 3)
    with pytest.raises(ValueError, match="dt_s"):
        tracker.predict(-1.0)

"""`--estimators polytope,ellipsoid,ekf`: the ellipsoidal filter and the EKF on the live
loop's detections (each at its own time, with its motion slack), judged on the ground truth
exactly; the ellipsoid's soundness for the motion slack decided with exact arithmetic."""

from __future__ import annotations

import json
import math
import warnings
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest

from hilloc.cli import main
from hilloc.estimators.ellipsoidal_lab import EllipsoidalLabLocalizer, LidarPose, lidar_data
from hilloc.estimators.ellipsoids import Ellipsoid
from hilloc.estimators.types import Detection
from hilloc.evaluation.ellipsoid_truth import disk_verdict
from hilloc.evaluation.truth import INSIDE, OUTSIDE, UNDECIDED
from hilloc.geometry import Arc
from hilloc.live.comparison import parse_estimators
from hilloc.simulation import lab
from hilloc.simulation.sessions import write_detection_session

from exact_oracle import direction_in_arc

ESTIMATOR_KEYS = ["steps", "checked", "contained", "outside", "undecided", "faults", "area_m2", "step_ms"]
LIVE_KEYS = ["steps", "checked", "contained", "set_age_ms", "step_ms", "dropped"]
REPLAY_KEYS = ["steps", "checked", "contained", "body_contained", "empty_sets", "reinitializations", "late_folded",
               "too_late", "area_m2", "dropped"]  # fmt: skip
SIDE_ENTITIES = {
    "/world/estimators/ellipsoid/set",
    "/world/estimators/ekf/set",
    "/plots/estimators/ellipsoid/containment",
    "/plots/estimators/ellipsoid/area",
    "/plots/estimators/ellipsoid/step_ms",
    "/plots/estimators/ekf/containment",
    "/plots/estimators/ekf/area",
    "/plots/estimators/ekf/step_ms",
    "/plots/estimators/polytope/step_ms",
    "/world/robot/marker_set",
}


def entities(rrd: Path) -> set[str]:
    rerun_chunk = pytest.importorskip("rerun.chunk")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return {c.entity_path for c in rerun_chunk.RrdReader(rrd).stream()}


def check_estimators(summary: dict, names: list[str]) -> None:
    assert list(summary["estimators"]) == names
    for name in names:
        entry = summary["estimators"][name]
        assert list(entry) == ESTIMATOR_KEYS
        assert list(entry["area_m2"]) == ["mean", "median", "p95"] and list(entry["step_ms"]) == ["median", "p99"]
        assert entry["steps"] == summary["steps"] and entry["checked"] > 0
        assert entry["step_ms"]["median"] > 0 and entry["area_m2"]["mean"] > 0
    poly = summary["estimators"]["polytope"]
    assert (poly["checked"], poly["contained"]) == (summary["checked"], summary["contained"])
    # The guaranteed ones hold the truth at every checked step; the EKF is only counted.
    for name in ("polytope", "ellipsoid"):
        entry = summary["estimators"][name]
        assert entry["contained"] == entry["checked"] and entry["outside"] == 0
    ekf = summary["estimators"]["ekf"]
    assert ekf["contained"] + ekf["outside"] == ekf["checked"]


def test_names_are_parsed_in_order_and_unknown_ones_refused(capsys):
    assert parse_estimators("ekf,polytope") == ("ekf", "polytope")
    with pytest.raises(ValueError, match="unknown estimator 'kalman'"):
        parse_estimators("polytope,kalman")
    with pytest.raises(ValueError, match="twice"):
        parse_estimators("ekf,ekf")
    assert main(["live", "--sim", "--estimators", "polytope,ukf"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--estimators: unknown estimator 'ukf'" in err and "known: polytope" in err
    assert main(["live", "--sim", "--sim-robots", "2", "--estimators", "polytope,ekf"]) == 2  # before any device
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "only with one robot" in err


def test_live_sim_runs_all_three_side_by_side(tmp_path, capsys):
    names = ["polytope", "ellipsoid", "ekf"]
    code = main(["live", "--sim", "--duration", "10", "--viewer", "none", "--recordings", str(tmp_path),
                 "--session", "three", "--estimators", ",".join(names),
                 "--summary-json", str(tmp_path / "s.json")])  # fmt: skip
    printed = capsys.readouterr().out
    assert code == 0
    summary = json.loads((tmp_path / "s.json").read_text())
    assert list(summary) == [*LIVE_KEYS, "estimators"]
    assert summary["steps"] > 60
    check_estimators(summary, names)
    assert "ellipsoidal filter (Calafiore, guaranteed): steps" in printed and "EKF 99 % ellipse" in printed
    assert entities(tmp_path / "three.rrd") >= SIDE_ENTITIES


@pytest.fixture(scope="module")
def clutter_log(tmp_path_factory):
    """A detection-only log with clutter and OptiTrack at 4-6 Hz, at the lab's calibration."""
    path = tmp_path_factory.mktemp("logs") / "clutter.mcap"
    poses = {f"lidar{k + 1}": p for k, p in enumerate(lab.LIDAR_POSES)}
    bearing = {name: math.radians(4.0) for name in poses}
    ranges = {name: 0.05 for name in poses}
    write_detection_session(path, Path("hardware/lab.toml").read_text(), Path("calibration/lab.toml").read_text(),
                            poses, bearing, ranges, duration_s=30, clutter_per_scan=0.5, seed=3,
                            truth_period_s=(0.17, 0.25))  # fmt: skip
    return path


def test_replay_runs_all_three_and_the_default_adds_no_key(clutter_log, tmp_path, capsys):
    names = ["polytope", "ellipsoid", "ekf"]
    out = tmp_path / "s.json"
    assert main(["replay", str(clutter_log), "--out", str(tmp_path / "r.rrd"), "--summary-json", str(out),
                 "--estimators", ",".join(names)]) == 0  # fmt: skip
    summary = json.loads(out.read_text())
    assert list(summary) == [*REPLAY_KEYS, "estimators"]
    check_estimators(summary, names)
    assert entities(tmp_path / "r.rrd") >= SIDE_ENTITIES
    assert main(["replay", str(clutter_log), "--out", str(tmp_path / "d.rrd"), "--summary-json", str(out)]) == 0
    assert list(json.loads(out.read_text())) == REPLAY_KEYS
    assert "ellipsoidal filter" not in capsys.readouterr().out.split("replay")[-1]


# ----- the ellipsoid's bounds for a detection with motion slack, decided exactly -------------------

E_A, E_R, U, U_PHI = math.radians(2.0), 0.03, 0.01, math.radians(0.5)


def _case(rng: np.random.Generator, slack_scale: float = 1.0):
    """A lidar (calibrated and true pose), the marker at the detection's time and now, the
    detection (noise at 1 - 1e-9 of its bounds) and its exact motion slack."""
    phi = rng.uniform(-math.pi, math.pi)
    lidar = LidarPose(0.3, -0.2, phi, E_A, E_R, U, U_PHI)
    off = rng.choice([-1, 1], size=2) * U * rng.uniform(0.5, 1, size=2)  # the true pose within the box
    true_xy = (0.3 + off[0], -0.2 + off[1])
    true_phi = phi + rng.choice([-1, 1]) * U_PHI
    r, direction = rng.uniform(0.4, 3.0), rng.uniform(-math.pi, math.pi)
    then = np.array([true_xy[0] + r * math.cos(direction), true_xy[1] + r * math.sin(direction)])
    moved = rng.uniform(0.0, 0.08) * slack_scale
    heading = rng.uniform(-math.pi, math.pi)
    now = then + moved * np.array([math.cos(heading), math.sin(heading)])
    dx, dy = Fraction(now[0]) - Fraction(then[0]), Fraction(now[1]) - Fraction(then[1])
    slack = math.nextafter(math.hypot(float(dx), float(dy)), math.inf)
    while Fraction(slack) ** 2 < dx * dx + dy * dy:
        slack = math.nextafter(slack, math.inf)
    k = 1 - 1e-9
    d = then - np.array(true_xy)
    det = Detection(math.atan2(d[1], d[0]) - true_phi + rng.choice([-1, 1]) * k * E_A,
                    float(np.hypot(*d)) + rng.choice([-1, 1]) * k * E_R, motion_slack_m=slack)  # fmt: skip
    return lidar, det, now


def _prior(rng: np.random.Generator, point: np.ndarray) -> Ellipsoid:
    """A random ellipse holding ``point``, often close to its boundary."""
    a = rng.normal(size=(2, 2)) * 0.1
    shape = a @ a.T + np.eye(2) * 1e-3
    offset = rng.normal(size=2) * 0.05
    q = float(offset @ np.linalg.solve(shape, offset))
    return Ellipsoid(point + offset, shape * q / rng.choice([0.5, 0.99, 0.999999]))


def _holds(lidar: LidarPose, y: float, kind: str, half_width: float, now: np.ndarray) -> bool:
    """Whether the marker now satisfies the datum's bound about the calibrated pose, exactly
    (range: on squares over Q; bearing: the direction at 60 digits)."""
    dx, dy = Fraction(now[0]) - Fraction(lidar.x_m), Fraction(now[1]) - Fraction(lidar.y_m)
    if kind == "range":
        lo, hi = Fraction(y) - Fraction(half_width), Fraction(y) + Fraction(half_width)
        return dx * dx + dy * dy <= hi * hi and (lo <= 0 or dx * dx + dy * dy >= lo * lo)
    return direction_in_arc(dx, dy, Arc.around(lidar.heading_rad + y, half_width))


def test_the_slack_widened_bounds_hold_for_the_marker_now_exactly():
    rng = np.random.default_rng(11)
    checked = 0
    for _ in range(400):
        lidar, det, now = _case(rng)
        prior = _prior(rng, now)
        data = lidar_data(lidar, det, prior)
        if data is None:
            continue
        for y, model in data:
            assert _holds(lidar, y, model.kind, model.half_width, now), (det, model)
            checked += 1
    assert checked > 400


def test_without_the_slack_the_bounds_fail():
    """The same cases with the slack left out: the marker now breaks some bound (the test can fail)."""
    rng = np.random.default_rng(11)
    broken = 0
    for _ in range(400):
        lidar, det, now = _case(rng)
        data = lidar_data(lidar, Detection(det.bearing_rad, det.range_m), _prior(rng, now))
        broken += any(not _holds(lidar, y, m.kind, m.half_width, now) for y, m in data or [])
    assert broken > 50


def test_the_ellipsoid_updated_with_slack_holds_the_marker_now_exactly():
    rng = np.random.default_rng(12)
    updated = 0
    for _ in range(150):
        lidar, det, now = _case(rng)
        ell = EllipsoidalLabLocalizer([lidar], 0.1, _prior(rng, now))
        status = ell.update({0: [det, Detection(det.bearing_rad + 0.9, 1.5)]})  # a clutter detection too
        assert status.ok, status
        assert ell.state.ellipsoid.contains(now)  # exact near the boundary
        updated += status.used
    assert updated > 100


def test_the_ellipse_judge_decides_disks_exactly():
    circle = Ellipsoid(np.array([0.0, 0.0]), np.eye(2))
    assert disk_verdict(circle, (1.0, 0.0), Fraction(0)) == INSIDE  # on the boundary
    assert disk_verdict(circle, (math.nextafter(1.0, 2.0), 0.0), Fraction(0)) == OUTSIDE
    assert disk_verdict(circle, (0.5, 0.0), Fraction(1, 2)) == INSIDE
    assert disk_verdict(circle, (0.5, 0.0), Fraction(1, 2) + Fraction(1, 10**30)) == UNDECIDED
    assert disk_verdict(circle, (2.0, 0.0), Fraction(1)) == UNDECIDED  # touches at (1, 0)
    assert disk_verdict(circle, (2.0, 0.0), Fraction(1) - Fraction(1, 10**30)) == OUTSIDE
    flat = Ellipsoid(np.array([0.0, 0.0]), np.diag([4.0, 0.01]))
    assert disk_verdict(flat, (0.0, 0.0), Fraction(1, 10)) == INSIDE
    assert disk_verdict(flat, (0.0, 0.0), Fraction(1, 10) + Fraction(1, 10**15)) == UNDECIDED


def test_valet_takes_the_ekf_and_says_why_not_the_ellipsoid(capsys):
    assert main(["valet", "--steps", "12", "--estimators", "polytope,fastslam,ekf"]) == 0
    rows = {line.split()[0]: line.split() for line in capsys.readouterr().out.splitlines()[1:]}
    assert set(rows) == {"set_method", "fastslam", "ekf"}
    assert rows["set_method"][1] == "100.0%" and 0 < float(rows["ekf"][3]) <= 1  # body in; m1
    assert main(["valet", "--estimators", "polytope,ellipsoid"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "latent correspondence" in err


def test_side_estimators_follow_the_pipelines_timing_rules():
    from hilloc.config import load_calibration, load_hardware
    from hilloc.live.comparison import SideEstimators

    hardware = load_hardware("hardware/lab.toml")
    calibration = load_calibration("calibration/lab.toml", hardware)
    side = SideEstimators(("polytope", "ellipsoid", "ekf"), hardware, calibration, max_lag_s=1.0)
    assert side.names == ("ellipsoid", "ekf")
    c = calibration.lidars[0]
    marker = np.array([0.15, -0.65])
    d = marker - np.array([c.x_m, c.y_m])
    det = Detection(math.atan2(d[1], d[0]) - c.heading_rad, float(np.hypot(*d)))
    # first, newer, late by 0.1 s, 2.2 s too late: the sets' time stays the newest batch's
    for step, (t, sets_time) in enumerate(((10.0, 10.0), (10.2, 10.2), (10.1, 10.2), (8.0, 10.2)), start=1):
        side.collect(0, t, [det])
        steps = side.run(step)
        assert [s.name for s in steps] == ["ellipsoid", "ekf"] and all(s.ok for s in steps)
        assert side.time_s == sets_time and all(s.time_s == sets_time for s in steps)
    tally = side.tallies["ellipsoid"]
    assert (tally.steps, tally.late_folded, tally.too_late, tally.faults) == (4, 1, 1, 0)
    assert side.run(5) == []  # nothing was folded since
    verdicts = side.judge(1, None, 0.1)
    assert verdicts == [] and tally.unchecked == 1 and 1 not in side._pending
    side.forget()
    assert not side._pending and tally.unchecked == 4

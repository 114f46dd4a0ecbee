"""Calibration on sessions with a known truth: poses, per-lidar bounds, clock offset, v_max;
then the round trip (calibrate, replay with the result: containment at every step)."""

import math
from pathlib import Path

import pytest

from hilloc.calibration.fit import CalibrationError
from hilloc.calibration.session import calibrate, check
from hilloc.cli import main
from hilloc.config import load_calibration, load_hardware
from hilloc.live.service import replay
from hilloc.simulation import lab
from hilloc.simulation.sessions import write_detection_session
from hilloc.simulation.world import Pose2D

HARDWARE = Path("hardware/lab.toml").read_text()
CALIBRATION = Path("calibration/lab.toml").read_text()  # nominal poses: the first guess
TRUE = {
    f"lidar{k + 1}": Pose2D(p.x + 0.03 * (k - 1), p.y - 0.02, p.heading + math.radians(1.5 * (k - 1)))
    for k, p in enumerate(lab.LIDAR_POSES)
}
BEARING = {"lidar1": math.radians(2.0), "lidar2": math.radians(4.0), "lidar3": math.radians(3.0)}
RANGE = {"lidar1": 0.03, "lidar2": 0.05, "lidar3": 0.04}
OFFSET = 0.08


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    path = tmp_path_factory.mktemp("logs") / "drive.mcap"
    truth = write_detection_session(path, HARDWARE, CALIBRATION, TRUE, BEARING, RANGE, clock_offset_s=OFFSET,
                                    duration_s=90, clutter_per_scan=0.5, seed=1)  # fmt: skip
    return path, truth


@pytest.fixture(scope="module")
def fitted(session):
    path, truth = session
    return calibrate([path])


def test_poses_bounds_offset_and_speed_are_recovered(session, fitted):
    _, truth = session
    _, fits, v_max, jitter = fitted
    for f in fits:
        p = TRUE[f.lidar_id]
        assert math.hypot(f.x_m - p.x, f.y_m - p.y) < 0.005, f.lidar_id
        assert abs(math.degrees(math.remainder(f.heading_rad - p.heading, 2 * math.pi))) < 0.2
        # The bound covers every error actually drawn, and is close to the configured one.
        assert truth.drawn_bearing_max[f.lidar_id] <= f.bearing_bound_rad + 1e-3
        assert f.bearing_bound_rad < 1.15 * BEARING[f.lidar_id]
        assert truth.drawn_range_max[f.lidar_id] <= f.range_bound_m + 2e-3
        assert f.range_bound_m < 1.15 * RANGE[f.lidar_id]
        assert abs(f.clock_offset_s - OFFSET) <= 0.04
        assert f.associated > 400 and f.clutter > 100 and f.trimmed == 0
        # The uncertainty sets L_i(0) that live starts from contain the true pose.
        assert max(abs(f.x_m - p.x), abs(f.y_m - p.y)) <= f.position_uncertainty_m
        assert abs(math.remainder(f.heading_rad - p.heading, 2 * math.pi)) <= f.heading_uncertainty_rad
    # Per-lidar bounds differ, as the data does (not one global maximum).
    assert len({round(f.bearing_bound_rad, 3) for f in fits}) == 3
    assert truth.max_speed_mps * 0.98 < v_max < truth.max_speed_mps + 0.02
    assert 0 < jitter < 0.002


def test_the_calibrated_bounds_hold_on_their_own_data(fitted):
    _, fits, _, _ = fitted
    for f in fits:
        assert (abs(f.bearing_residuals) <= f.bearing_bound_rad).all()
        assert (abs(f.range_residuals) <= f.range_bound_m).all()


def test_cli_writes_a_calibration_live_reads_and_replay_contains_the_truth(session, tmp_path, capsys):
    path, _ = session
    out = tmp_path / "lab.toml"
    assert main(["calibrate", str(path), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "lidar2: pose" in printed and "clutter" in printed and f"wrote {out}" in printed
    import warnings

    from rerun.chunk import RrdReader

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        report = {c.entity_path for c in RrdReader(out.with_suffix(".report.rrd")).stream()}
    assert {"/map/lidars/lidar1", "/map/truth_track", "/residuals"} <= report
    assert out.with_suffix(".report.png").stat().st_size > 50_000  # the residual plots, bounds drawn
    calibration = load_calibration(out, load_hardware("hardware/lab.toml"))
    assert calibration.provenance["recordings"] == [str(path)] and calibration.provenance["samples"]["lidar1"] > 400
    assert calibration.provenance["trimmed"] == {"lidar1": 0, "lidar2": 0, "lidar3": 0}
    summary, steps, _, report = replay(path, tmp_path / "replay.rrd", calibration_path=out)
    assert report.error is None
    assert summary.checked > 500 and summary.marker_contained == summary.checked
    assert all(s["ok"] for s in steps)


def test_trimming_is_explicit_and_counted(session, tmp_path, capsys):
    path, _ = session
    out = tmp_path / "trimmed.toml"
    assert main(["calibrate", str(path), "--out", str(out), "--trim-fraction", "0.01"]) == 0
    assert "4 trimmed" in capsys.readouterr().out  # 1 % of ~495 samples per lidar
    provenance = load_calibration(out).provenance
    assert provenance["trim_fraction"] == 0.01 and all(v >= 4 for v in provenance["trimmed"].values())


def test_check_on_a_held_out_log(fitted, tmp_path):
    held_out = tmp_path / "held_out.mcap"
    write_detection_session(held_out, HARDWARE, CALIBRATION, TRUE, BEARING, RANGE, clock_offset_s=OFFSET,
                            duration_s=40, seed=7)  # fmt: skip
    out = tmp_path / "fitted.toml"
    assert main(["calibrate", str(fitted[0].logs[0]), "--out", str(out)]) == 0
    fractions = check(held_out, out)
    assert all(f < 0.05 for f in fractions.values())
    # A calibration with half the bounds misses a large part of the same held-out data.
    tight = tmp_path / "tight.toml"
    text = out.read_text()
    for f in fitted[1]:
        text = text.replace(f"bearing_bound_deg = {math.degrees(f.bearing_bound_rad)!r}",
                            f"bearing_bound_deg = {math.degrees(f.bearing_bound_rad) / 2!r}")  # fmt: skip
    tight.write_text(text)
    assert all(f > 0.2 for f in check(held_out, tight).values())


def test_bad_sessions_are_refused_and_nothing_is_written(tmp_path, capsys):
    short = tmp_path / "short.mcap"
    write_detection_session(short, HARDWARE, CALIBRATION, TRUE, BEARING, RANGE, duration_s=5)
    out = tmp_path / "never.toml"
    assert main(["calibrate", str(short), "--out", str(out)]) == 2
    assert "scans with detections, need at least 50" in capsys.readouterr().err and not out.exists()

    still = tmp_path / "still.mcap"
    write_detection_session(still, HARDWARE, CALIBRATION, TRUE, BEARING, RANGE, duration_s=30, max_speed_mps=0.005)
    with pytest.raises(CalibrationError, match="the pose is not observable"):
        calibrate([still])

    assert main(["calibrate", str(tmp_path / "missing.mcap"), "--out", str(out)]) == 2
    assert "missing.mcap: no such file" in capsys.readouterr().err


def test_logs_without_truth_or_from_another_lab_are_refused(tmp_path):
    from hilloc.live.recording import RecordingWriter

    no_truth = tmp_path / "no_truth.mcap"
    writer = RecordingWriter(no_truth)
    writer.config(HARDWARE, CALIBRATION)
    writer.close()
    with pytest.raises(CalibrationError, match="no OptiTrack frames of rigid body 'robot'"):
        calibrate([no_truth])
    a, b = tmp_path / "a.mcap", tmp_path / "b.mcap"
    write_detection_session(a, HARDWARE, CALIBRATION, TRUE, BEARING, RANGE, duration_s=5)
    other = HARDWARE.replace("[[-2.84, -3.76], [3.16, -3.76]", "[[-9.0, -9.0], [9.0, -9.0]")
    write_detection_session(b, other, CALIBRATION, TRUE, BEARING, RANGE, duration_s=5)
    with pytest.raises(CalibrationError, match="from another lab"):
        calibrate([a, b])


def test_without_out_a_new_file_is_written_never_over_the_committed_one(session, tmp_path, monkeypatch, capsys):
    path, _ = session
    committed = tmp_path / "calibration" / "lab.toml"
    committed.parent.mkdir()
    committed.write_text(CALIBRATION)
    monkeypatch.chdir(tmp_path)
    assert main(["calibrate", str(path)]) == 0
    assert "wrote calibration/drive.toml" in capsys.readouterr().out
    assert main(["calibrate", str(path)]) == 0
    assert "wrote calibration/drive-2.toml" in capsys.readouterr().out
    assert committed.read_text() == CALIBRATION
    assert load_calibration(tmp_path / "calibration" / "drive-2.toml").provenance["recordings"] == [str(path)]


def test_a_drive_that_saw_little_of_a_lidars_view_is_a_warning(session, fitted):
    from dataclasses import replace

    import numpy as np

    from hilloc.calibration.session import coverage_warnings

    data, fits, _, _ = fitted
    # The session drives a 0.7 m x 0.5 m figure in a 6 m x 6 m field, around which the lidars
    # could see the robot in every direction: each one is warned about, by name.
    warnings = coverage_warnings(data, fits)
    assert [w.split(":")[0] for w in warnings] == ["lidar1", "lidar2", "lidar3"]
    assert "% of its view of the test field (bearings " in warnings[1]
    everywhere = [replace(f, true_bearings_rad=np.linspace(-np.pi, np.pi, 400)) for f in fits]
    assert coverage_warnings(data, everywhere) == []

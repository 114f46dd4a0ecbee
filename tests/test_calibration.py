"""Calibration on sessions with a known truth: poses, per-lidar bounds, clock offset, v_max;
then the round trip (calibrate, replay with the result: containment at every step)."""

import math
import statistics
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest

from hilloc.calibration.fit import CalibrationError, TruthTrack, speed_bound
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


def test_poses_offset_and_speed_are_recovered(session, fitted):
    _, truth = session
    _, fits, v_max, jitter = fitted
    assert [f.lidar_id for f in fits] == list(TRUE)
    for f in fits:
        p = TRUE[f.lidar_id]
        assert math.hypot(f.x_m - p.x, f.y_m - p.y) < 0.005, f.lidar_id
        assert abs(math.degrees(math.remainder(f.heading_rad - p.heading, 2 * math.pi))) < 0.2
        assert abs(f.clock_offset_s - OFFSET) <= 0.04
        assert f.associated > 400 and f.clutter > 100 and f.trimmed == 0
        # The uncertainty sets L_i(0) that live starts from contain the true pose.
        assert max(abs(f.x_m - p.x), abs(f.y_m - p.y)) <= f.position_uncertainty_m
        assert abs(math.remainder(f.heading_rad - p.heading, 2 * math.pi)) <= f.heading_uncertainty_rad
    # Per-lidar bounds differ, as the data does (not one global maximum).
    assert len({round(f.bearing_bound_rad, 3) for f in fits}) == 3
    # v_max bounds the track's speed over every dt, OptiTrack's jitter included (see
    # test_speed_bound_holds_for_every_dt_on_a_jittered_track): above the robot's top speed,
    # below it plus what 0.2 mm of jitter can add over one 120 Hz frame.
    assert truth.max_speed_mps < v_max < truth.max_speed_mps + 0.2
    assert 0 < jitter < 0.002


@pytest.fixture(scope="module")
def seeded(session, fitted, tmp_path_factory):
    """Three sessions with fresh noise, each calibrated: (truth, fits) per seed."""
    folder = tmp_path_factory.mktemp("seeded")
    runs = [(session[1], fitted[1])]
    for seed in (2, 3):
        path = folder / f"drive{seed}.mcap"
        truth = write_detection_session(path, HARDWARE, CALIBRATION, TRUE, BEARING, RANGE, clock_offset_s=OFFSET,
                                        duration_s=90, clutter_per_scan=0.5, seed=seed)  # fmt: skip
        runs.append((truth, calibrate([path])[1]))
    return runs


def test_calibrated_bounds_cover_the_noise_the_simulator_drew(seeded):
    """Issue 9, item 4: the largest residual at the minimax pose is biased low (the fit
    absorbs part of the noise, and a sample maximum is below the support). Every bound must
    reach the support the noise was drawn from, hence every noise value drawn."""
    short = []
    for truth, fits in seeded:
        assert [f.lidar_id for f in fits] == list(TRUE)
        for f in fits:
            assert truth.drawn_bearing_max[f.lidar_id] <= truth.bearing_bounds_rad[f.lidar_id]
            assert truth.drawn_range_max[f.lidar_id] <= truth.range_bounds_m[f.lidar_id]
            if f.bearing_bound_rad < truth.drawn_bearing_max[f.lidar_id]:
                short.append((f.lidar_id, "bearing below the drawn maximum"))
            if f.range_bound_m < truth.drawn_range_max[f.lidar_id]:
                short.append((f.lidar_id, "range below the drawn maximum"))
            if f.bearing_bound_rad < truth.bearing_bounds_rad[f.lidar_id]:
                short.append((f.lidar_id, "bearing below the support"))
            if f.range_bound_m < truth.range_bounds_m[f.lidar_id]:
                short.append((f.lidar_id, "range below the support"))
    assert short == [], f"{len(short)} shortfalls over 18 bounds: {short}"


def test_calibrated_bounds_are_not_absurdly_wide(seeded):
    ratios = [f.bearing_bound_rad / truth.bearing_bounds_rad[f.lidar_id] for truth, fits in seeded for f in fits]
    ratios += [f.range_bound_m / truth.range_bounds_m[f.lidar_id] for truth, fits in seeded for f in fits]
    assert len(ratios) == 18
    assert statistics.median(ratios) < 1.2 and max(ratios) < 1.5, sorted(ratios)


def _exact_displacement_within(track: TruthTrack, v_max: float, t0: float, t1: float) -> bool:
    """|z(t1) - z(t0)| <= v_max (t1 - t0) on the linearly interpolated track, decided exactly."""

    def at(t: float) -> tuple[Fraction, Fraction]:
        k = min(max(int(np.searchsorted(track.times, t, side="right")), 1), len(track.times) - 1)
        ta, tb = Fraction(float(track.times[k - 1])), Fraction(float(track.times[k]))
        w = (Fraction(t) - ta) / (tb - ta)
        (xa, ya), (xb, yb) = (Fraction(float(v)) for v in track.xy[k - 1]), (Fraction(float(v)) for v in track.xy[k])
        return xa + w * (xb - xa), ya + w * (yb - ya)

    (x0, y0), (x1, y1) = at(t0), at(t1)
    return (x1 - x0) ** 2 + (y1 - y0) ** 2 <= (Fraction(v_max) * (Fraction(t1) - Fraction(t0))) ** 2


def _sprint_track() -> TruthTrack:
    """The issue's figure: at rest, 0.1 s at 0.117 m/s (a sprint shorter than the 0.2 s
    window the speed used to be averaged over), at rest again; OptiTrack at 120 Hz."""
    times = 1000.0 + np.arange(240) / 120.0
    start = times[120]
    x = 0.117 * (np.clip(times, start, start + 0.1) - start)
    return TruthTrack(times, np.column_stack((0.5 + x, np.full_like(x, -0.4))))


def test_speed_bound_holds_over_a_sprint_shorter_than_the_window():
    """Issue 9, item 6: averaged over 0.2 s windows, v_max allowed 0.0066 m where the robot
    moved 0.0117 m. The bound must hold for every dt the live loop steps by: it predicts by
    the time between consecutive detections, of any lidar, which can be any dt >= 0."""
    track = _sprint_track()
    v_max, _ = speed_bound(track)
    start = float(track.times[120])
    assert _exact_displacement_within(track, v_max, start, start + 0.1)
    assert _exact_displacement_within(track, v_max, start + 0.01, start + 0.01 + 1e-6)
    times = [float(t) for t in track.times]
    outside = [(i, j) for i in range(len(times)) for j in range(i + 1, min(i + 60, len(times)))
               if not _exact_displacement_within(track, v_max, times[i], times[j])]  # fmt: skip
    assert outside == []
    assert v_max < 0.117 * 1.001  # and not wider than the sprint's speed


def test_speed_bound_holds_for_every_dt_on_a_jittered_track(session):
    """On a recorded track (0.2 mm jitter at 120 Hz): every frame step, and 3000 random
    (t, dt) between frames with dt from 1 us to 1 s, decided exactly."""
    from hilloc.calibration.session import collect

    path, _ = session
    track = collect([path]).truth
    v_max, _ = speed_bound(track)
    times = [float(t) for t in track.times]
    pairs = list(zip(times[:-1], times[1:], strict=True))
    rng = np.random.default_rng(5)
    starts = rng.uniform(times[0], times[-1] - 1.0, 3000)
    pairs += [(float(t), float(t + dt)) for t, dt in zip(starts, 10.0 ** rng.uniform(-6, 0, 3000), strict=True)]
    outside = [p for p in pairs if not _exact_displacement_within(track, v_max, *p)]
    assert len(pairs) > 13000 and outside == []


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
    assert len(steps) > 500 and [s for s in steps if not s["ok"]] == []


def test_trimming_is_explicit_and_counted(session, tmp_path, capsys):
    path, _ = session
    out = tmp_path / "trimmed.toml"
    assert main(["calibrate", str(path), "--out", str(out), "--trim-fraction", "0.01"]) == 0
    assert "4 trimmed" in capsys.readouterr().out  # 1 % of ~495 samples per lidar
    provenance = load_calibration(out).provenance
    assert provenance["trim_fraction"] == 0.01
    assert sorted(provenance["trimmed"]) == list(TRUE) and min(provenance["trimmed"].values()) >= 4


def test_no_held_out_detection_falls_outside_the_bounds(fitted, tmp_path):
    """A second session with fresh noise: every associated detection inside the bounds."""
    held_out = tmp_path / "held_out.mcap"
    write_detection_session(held_out, HARDWARE, CALIBRATION, TRUE, BEARING, RANGE, clock_offset_s=OFFSET,
                            duration_s=40, seed=7)  # fmt: skip
    out = tmp_path / "fitted.toml"
    assert main(["calibrate", str(fitted[0].logs[0]), "--out", str(out)]) == 0
    assert check(held_out, out) == {"lidar1": 0.0, "lidar2": 0.0, "lidar3": 0.0}
    # A calibration with half the bearing bounds misses a large part of the same held-out data.
    tight = tmp_path / "tight.toml"
    text = out.read_text()
    for f in fitted[1]:
        line = f"bearing_bound_deg = {math.degrees(f.bearing_bound_rad)!r}"
        assert line in text
        text = text.replace(line, f"bearing_bound_deg = {math.degrees(f.bearing_bound_rad) / 2!r}")
    tight.write_text(text)
    fractions = check(held_out, tight)
    assert sorted(fractions) == list(TRUE) and min(fractions.values()) > 0.2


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

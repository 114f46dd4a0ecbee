"""Replay and calibration on logs as real labs record them: ground truth at ~4 Hz, frozen
truth, malformed and truncated files; replay's outputs (raw log, JSON summary), nothing
dropped offline."""

import json
import math
import re
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
from mcap.writer import CompressionType, Writer

from hilloc.calibration.fit import TruthTrack, speed_bound
from hilloc.calibration.session import calibrate
from hilloc.cli import main
from hilloc.live.recording import ReadReport, RecordingError, RecordingWriter, read_recording
from hilloc.live.service import replay
from hilloc.simulation import lab
from hilloc.simulation.sessions import write_detection_session
from hilloc.simulation.world import Pose2D

HARDWARE = Path("hardware/lab.toml").read_text()
CALIBRATION = Path("calibration/lab.toml").read_text()
TRUE = {
    f"lidar{k + 1}": Pose2D(p.x + 0.03 * (k - 1), p.y - 0.02, p.heading + math.radians(1.5 * (k - 1)))
    for k, p in enumerate(lab.LIDAR_POSES)
}
NOMINAL = {f"lidar{k + 1}": p for k, p in enumerate(lab.LIDAR_POSES)}
BEARING = {"lidar1": math.radians(2.0), "lidar2": math.radians(4.0), "lidar3": math.radians(3.0)}
RANGE = {"lidar1": 0.03, "lidar2": 0.05, "lidar3": 0.04}
SUMMARY_KEYS = {"steps", "checked", "contained", "body_contained", "empty_sets", "reinitializations", "late_folded",
                "too_late", "area_m2", "dropped"}  # fmt: skip


@pytest.fixture(scope="module")
def sparse_log(tmp_path_factory):
    """Truth 0.17-0.46 s apart, as in the lab's OptiTrack export, and frozen for 2.9 s once."""
    path = tmp_path_factory.mktemp("logs") / "sparse.mcap"
    write_detection_session(path, HARDWARE, CALIBRATION, NOMINAL, BEARING, RANGE, duration_s=120,
                            clutter_per_scan=0.5, seed=1, truth_period_s=(0.17, 0.46),
                            frozen=((30.0, 2.9),))  # fmt: skip
    return path


def test_replay_checks_sparse_truth_soundly(sparse_log, tmp_path, capsys):
    summary_file = tmp_path / "summary.json"
    out_log = tmp_path / "out.mcap"
    code = main(["replay", str(sparse_log), "--out", str(tmp_path / "r.rrd"), "--out-log", str(out_log),
                 "--summary-json", str(summary_file)])  # fmt: skip
    assert code == 0
    printed = capsys.readouterr().out
    summary = json.loads(summary_file.read_text())
    assert set(summary) == SUMMARY_KEYS and set(summary["area_m2"]) == {"mean", "median", "p95"}
    # With a 0.1 s gap limit none of these steps was checked; judged on the reachable set most are.
    assert summary["steps"] > 1500 and summary["checked"] > 0.9 * summary["steps"]
    assert summary["contained"] == summary["checked"] and summary["body_contained"] == summary["checked"]
    assert summary["empty_sets"] == summary["reinitializations"] == 0
    assert summary["dropped"] == {"rerun": 0, "recorder": 0}
    assert 0 < summary["area_m2"]["median"] <= summary["area_m2"]["p95"] < 0.1
    assert "undecided" in printed and "frozen repeats of the last pose" in printed
    assert "nan" not in printed and "raw log None" not in printed and "latency" not in printed
    # The raw log of the replay holds the input's channels and the recomputed steps, and
    # replays to the same steps again.
    topics = {m.topic for m in read_recording(out_log)}
    assert {"/config", "/mocap/frame", "/lidar/lidar1/detections", "/estimate/step"} <= topics
    again, computed, recorded, report = replay(out_log, tmp_path / "again.rrd")
    assert report.error is None and computed == recorded and len(recorded) == summary["steps"]
    assert {**again.as_json(), "dropped": summary["dropped"]} == summary


def test_calibration_works_on_sparse_truth_and_says_what_it_left_out(sparse_log, capsys):
    import sys

    _, fits, v_max, _ = calibrate([sparse_log], out=sys.stdout)
    printed = capsys.readouterr().out
    assert "frozen repeats of the last pose" in printed and "scans with detections usable" in printed
    assert "left out" in printed
    for f in fits:
        p = NOMINAL[f.lidar_id]
        assert math.hypot(f.x_m - p.x, f.y_m - p.y) < 0.01
        assert f.bearing_bound_rad >= BEARING[f.lidar_id] * 0.9 and f.range_bound_m >= RANGE[f.lidar_id] * 0.9
    assert 0.1 <= v_max < 0.3


def test_frozen_truth_does_not_inflate_v_max(tmp_path, capsys):
    import sys

    path = tmp_path / "frozen.mcap"
    write_detection_session(path, HARDWARE, CALIBRATION, TRUE, BEARING, RANGE, duration_s=60, seed=2,
                            frozen=((20.0, 2.9), (40.0, 1.0)))  # fmt: skip
    _, _, v_max, _ = calibrate([path], out=sys.stdout)
    # Sound for every dt, v_max carries OptiTrack's frame-to-frame jitter (~2.3x the 0.1 m/s
    # drive, tests/test_calibration.py); a freeze kept in would add its jump on top.
    assert v_max < 0.3
    frozen = int(re.search(r"(\d+) frozen repeats", capsys.readouterr().out).group(1))
    assert 460 < frozen < 470  # 2.9 s and 1.0 s at 120 Hz, less the first frame of each
    # Kept, the 2.9 s freeze and its ~0.29 m jump read as ~0.8 m/s.
    frames = [m.payload for m in read_recording(path) if m.topic == "/mocap/frame"]
    every = TruthTrack(np.array([f.t_received_s for f in frames]),
                       np.array([(f.bodies[0].x_m, f.bodies[0].y_m) for f in frames]))  # fmt: skip
    assert speed_bound(every)[0] > 0.5


def test_offline_replay_drops_nothing_even_with_a_slow_viewer(sparse_log, tmp_path, monkeypatch):
    from hilloc.live import rerun_sink

    original = rerun_sink.RerunSink.step

    def slow_step(self, *args):
        time.sleep(0.001)
        return original(self, *args)

    monkeypatch.setattr(rerun_sink.RerunSink, "step", slow_step)
    summary, computed, _, _ = replay(sparse_log, tmp_path / "slow.rrd")
    assert summary.sink_drops == {"rerun": 0}
    import rerun.chunk

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rows = sum(c.num_rows for c in rerun.chunk.RrdReader(tmp_path / "slow.rrd").stream()
                   if c.entity_path == "/world/robot/marker_set")  # fmt: skip
    assert rows == len(computed) == summary.steps


def _log(path: Path, messages, config=None) -> None:
    """A raw log written with the mcap library: (topic, payload dict) in order."""
    with open(path, "wb") as f:
        w = Writer(f, compression=CompressionType.NONE, use_chunking=False)
        w.start(profile="hilloc", library="test")
        schema = w.register_schema("any", "jsonschema", b'{"type":"object"}')
        channels = {}
        cfg = config or {"format_version": 1, "hardware_toml": HARDWARE, "calibration_toml": CALIBRATION}
        for k, (topic, payload) in enumerate([("/config", cfg), *messages]):
            if topic not in channels:
                channels[topic] = w.register_channel(topic, "json", schema)
            w.add_message(channels[topic], k, json.dumps(payload).encode(), k, k)
        w.finish()


BODY = {"name": "robot", "body_id": 1, "x_m": 0.1, "y_m": -0.6, "heading_rad": 0.0, "height_m": 0.25,
        "tracking_valid": True, "mean_error_m": 0.0002}  # fmt: skip
FRAME = {"frame_number": 1, "server_time_s": 1.0, "t_received_s": 1.0, "wall_time_s": 1.0, "bodies": [BODY]}


def test_a_missing_field_is_one_line_naming_file_offset_topic_and_field(tmp_path, capsys):
    path = tmp_path / "bad.mcap"
    body = {k: v for k, v in BODY.items() if k != "mean_error_m"}
    _log(path, [("/mocap/frame", FRAME), ("/mocap/frame", {**FRAME, "bodies": [body]})])
    with pytest.raises(RecordingError) as e:
        list(read_recording(path))
    message = str(e.value)
    assert (
        message.startswith(f"{path}: byte ") and "/mocap/frame: bodies[0]: field 'mean_error_m' is missing" in message
    )
    offset = int(message.split("byte ")[1].split(":")[0])
    # The offset is the record's: a message record (opcode 0x05) starts there.
    assert path.read_bytes()[offset] == 0x05
    assert main(["replay", str(path), "--out", str(tmp_path / "x.rrd")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "field 'mean_error_m' is missing" in err and "Traceback" not in err


@pytest.mark.parametrize(
    ("topic", "payload", "expected"),
    [
        ("/mocap/frame", {**FRAME, "t_received_s": "soon"}, "field 't_received_s': expected a finite number"),
        ("/lidar/lidar1/detections", {"lidar_id": "lidar1", "time_s": 1.0, "detections": [
            {"bearing_rad": math.nan, "range_m": 1.0, "time_s": 1.0, "samples": 3}]},
         "detections[0]: field 'bearing_rad': expected a finite number"),
        ("/lidar/lidar1/scan", {"lidar_id": "lidar1", "serial": "X", "t_start_s": 0.0, "t_end_s": 0.1,
                                "wall_time_s": 0.0, "angles_rad": [0.0, 0.1], "ranges_m": [1.0],
                                "quality": [10, 10], "sample_times_s": [0.0, 0.05]},
         "field 'ranges_m': expected 2 values"),
        ("/lidar/lidar9/detections", {"lidar_id": "lidar9", "time_s": 1.0, "detections": [
            {"bearing_rad": 0.0, "range_m": 1.0, "time_s": 1.0, "samples": 3}]},
         "/lidar/lidar9/detections: field 'lidar_id': detections from unknown lidar 'lidar9'"),
    ],
)  # fmt: skip
def test_bad_fields_are_named(tmp_path, topic, payload, expected):
    path = tmp_path / "bad.mcap"
    _log(path, [("/mocap/frame", FRAME), (topic, payload)])
    with pytest.raises(RecordingError, match=expected.replace("[", r"\[").replace("]", r"\]")):
        replay(path, tmp_path / "x.rrd")


def test_format_version_is_checked(tmp_path):
    path = tmp_path / "future.mcap"
    _log(path, [], config={"format_version": 2, "hardware_toml": HARDWARE, "calibration_toml": CALIBRATION})
    with pytest.raises(
        RecordingError, match=r"/config: field 'format_version': expected 1 \(the version this hilloc reads\), got 2"
    ):  # noqa: E501
        replay(path, tmp_path / "x.rrd")
    _log(path, [], config={"hardware_toml": HARDWARE, "calibration_toml": CALIBRATION})
    with pytest.raises(RecordingError, match="field 'format_version' is missing"):
        replay(path, tmp_path / "x.rrd")


def test_a_truncated_log_says_why_it_stopped(tmp_path, capsys):
    path = tmp_path / "whole.mcap"
    writer = RecordingWriter(path)
    writer.config(HARDWARE, CALIBRATION)
    for k in range(50):
        writer.step({"step": k, "lidar_id": "lidar1", "time_s": float(k), "ok": True}, float(k))
    writer.close()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(path.read_bytes()[:-700])
    report = ReadReport()
    messages = list(read_recording(cut, report))
    assert 0 < len(messages) < 51
    assert "ends inside a record, with no footer" in report.error and report.unreadable_bytes > 0
    assert main(["replay", str(cut), "--out", str(tmp_path / "c.rrd")]) == 0
    assert "warning:" in capsys.readouterr().out

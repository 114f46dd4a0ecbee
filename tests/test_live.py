"""`hilloc live --sim` end to end: real readers and protocols against the emulated lab,
Rerun recording read back, raw log replayed to the same sets; and a lidar unplugged mid-run."""

import itertools
import json
import subprocess
import warnings
from pathlib import Path

import pytest

from hilloc.cli import main
from hilloc.live.recording import ReadReport, read_recording
from hilloc.live.service import replay

rerun_chunk = pytest.importorskip("rerun.chunk")

ENTITIES = {
    "/world/field",
    "/world/lidars/lidar1",
    "/world/lidars/lidar1/uncertainty",
    "/world/lidars/lidar1/scan",
    "/world/lidars/lidar1/detections",
    "/world/robot/marker_set",
    "/world/robot/body_set",
    "/world/robot/truth",
    "/world/robot/truth/trail",
    "/plots/containment/marker",
    "/plots/containment/body",
    "/plots/area/marker_set",
    "/plots/boundary_distance",
    "/plots/latency/step",
    "/plots/area/robot_set",
    "/plots/rates/lidars/lidar1_scans_per_s",
    "/plots/rates/optitrack/optitrack_frames_per_s",
    "/world/robot/follow",
    "/events",
}


def entities(rrd: Path) -> set[str]:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return {c.entity_path for c in rerun_chunk.RrdReader(rrd).stream()}


@pytest.fixture(scope="module")
def sim_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("recordings")
    code = main(["live", "--sim", "--duration", "20", "--viewer", "none", "--recordings", str(out), "--session", "sim",
                 "--summary-json", str(out / "summary.json")])  # fmt: skip
    return code, out


def test_the_summary_json_has_exactly_the_issue_keys(sim_run):
    _, out = sim_run
    summary = json.loads((out / "summary.json").read_text())
    assert list(summary) == ["steps", "checked", "contained", "set_age_ms", "step_ms", "dropped"]
    assert summary["steps"] > 150 and summary["contained"] == summary["checked"] > 0
    assert set(summary["set_age_ms"]) == set(summary["step_ms"]) == {"median", "p99"}
    # A set is younger than a revolution (180 ms at 5.5 Hz): folded as the sweep passes, not
    # when the scan completes. Generous for a loaded CI machine; the figures are benchmarked.
    assert 0 < summary["set_age_ms"]["median"] < 180
    assert set(summary["dropped"]) == {"rerun", "recorder"}


def test_live_sim_contains_the_truth_at_every_step(sim_run):
    code, out = sim_run
    assert code == 0  # non-zero if any checked step failed containment
    report = ReadReport()
    steps = [m.payload for m in read_recording(out / "sim.mcap", report) if m.topic == "/estimate/step"]
    assert report.error is None and len(steps) > 150
    assert all(s["ok"] for s in steps)


def test_the_recording_verifies_and_holds_the_entities(sim_run):
    _, out = sim_run
    rrd = out / "sim.rrd"
    result = subprocess.run(["rerun", "rrd", "verify", str(rrd)], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert entities(rrd) >= ENTITIES


def test_the_raw_log_replays_to_the_same_sets_bit_for_bit(sim_run, tmp_path):
    _, out = sim_run
    summary, computed, recorded, report = replay(out / "sim.mcap", tmp_path / "replay.rrd")
    assert report.error is None
    assert computed == recorded  # floats compared exactly
    assert summary.checked > 150 and summary.marker_contained == summary.checked
    assert {"/world/robot/marker_set", "/plots/containment/marker"} <= entities(tmp_path / "replay.rrd")


def test_a_log_cut_short_loses_only_its_tail(sim_run, tmp_path):
    _, out = sim_run
    data = (out / "sim.mcap").read_bytes()
    cut = tmp_path / "killed.mcap"
    cut.write_bytes(data[: len(data) * 2 // 3])  # the recorder killed two thirds in
    report = ReadReport()
    messages = list(read_recording(cut, report))
    assert len(messages) > 100 and report.error is not None and "stopped at byte" in report.error
    _, computed, recorded, _ = replay(cut, tmp_path / "killed.rrd")
    assert computed[: len(recorded)] == recorded


def test_one_lidar_unplugged_for_3_s(tmp_path, capsys):
    args = ["live", "--sim", "--duration", "14", "--viewer", "none", "--recordings", str(tmp_path)]
    code = main([*args, "--session", "fault", "--sim-unplug", "lidar2:5:3"])
    assert code == 0
    assert "marker inside" in capsys.readouterr().out
    # Judged on the times the readers stamped the scans with (the host's clock; the calibrated
    # clock offsets are 0, so steps are on it too), not on when the recorder wrote them, and
    # on the scans taken in: a step needs the bar in that lidar's view, which it can leave for
    # seconds. The run's clock starts once the service is up: 5 s is counted from then.
    messages = list(read_recording(tmp_path / "fault.mcap"))
    scans = {}
    for m in messages:
        if m.topic.endswith("/scan"):
            scans.setdefault(m.payload.lidar_id, []).append((m.payload.t_start_s, m.payload.t_end_s))
    steps = [(m.payload["lidar_id"], m.payload["time_s"]) for m in messages if m.topic == "/estimate/step"]
    first = min(t for taken in scans.values() for t, _ in taken)
    last = max(t for taken in scans.values() for _, t in taken)
    lidar2 = sorted(scans["lidar2"])
    out_from, back_at = max(((a[1], b[0]) for a, b in itertools.pairwise(lidar2)), key=lambda gap: gap[1] - gap[0])
    assert 2.5 < back_at - out_from < 7.0  # out for the 3 s, back within a few seconds of the device
    assert 2.0 < out_from - first < 7.0  # unplugged about 5 s in (the first scans come late when loaded)
    during = (out_from + 0.25, back_at - 0.25)
    for other in ("lidar1", "lidar3"):  # the others kept reading while lidar2 was out ...
        assert [t for t, _ in scans[other] if during[0] < t < during[1]], other
    assert [t for lidar, t in steps if lidar != "lidar2" and during[0] < t < during[1]]  # ... and estimating
    assert max(t for _, t in lidar2) > last - 1.0  # and lidar2 came back, to the end of the run


def test_a_detection_only_log_replays(tmp_path):
    """Bearings and ranges from another tool, no scans: replay folds them in."""
    import math

    from hilloc.live.recording import RecordingWriter
    from hilloc.perception.bar_detector import BarDetection
    from hilloc.simulation import lab

    hardware, calibration = Path("hardware/lab.toml"), Path("calibration/lab.toml")
    writer = RecordingWriter(tmp_path / "detections.mcap")
    writer.config(hardware.read_text(), calibration.read_text(), {"session": "exported", "sim": False})
    truth = (0.15, -0.65)
    for k in range(30):
        i, t = k % 3, 100.0 + 0.1 * k
        pose = lab.LIDAR_POSES[i]
        bearing = math.atan2(truth[1] - pose.y, truth[0] - pose.x) - pose.heading
        distance = math.hypot(truth[0] - pose.x, truth[1] - pose.y)
        writer.detections(f"lidar{i + 1}", t, [BarDetection(f"lidar{i + 1}", bearing, distance, t, 1)])
    writer.close()
    summary, computed, recorded, report = replay(tmp_path / "detections.mcap", tmp_path / "d.rrd")
    assert report.error is None and recorded == [] and len(computed) == 30 and all(s["ok"] for s in computed)
    from hilloc.geometry import ConvexPolygon

    final = ConvexPolygon(computed[-1]["marker_set"])
    assert final.contains(truth) and final.area < 0.05


def test_the_emulated_lab_runs_as_its_own_process():
    import json
    import sys

    proc = subprocess.Popen(
        [sys.executable, "-m", "hilloc.simulation.emulated_lab", "--seconds", "2"],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    where = json.loads(proc.stdout.readline())
    proc.stdin.close()
    assert proc.wait(timeout=20) == 0
    assert sorted(where["lidars"]) == ["lidar1", "lidar2", "lidar3"]
    assert all(url.startswith("socket://127.0.0.1:") for url in where["lidars"].values())
    assert where["natnet"][0] == "127.0.0.1"


def test_live_without_devices_says_what_is_missing(tmp_path, capsys):
    """On a machine with no lidars and no Motive, `hilloc live` runs, estimates nothing, names
    each device's error and exits non-zero."""
    code = main(["live", "--duration", "1.5", "--viewer", "none", "--recordings", str(tmp_path), "--session", "none"])
    out = capsys.readouterr().out
    assert code == 1
    assert "steps 0" in out
    assert "lidar1: last error: DeviceError: lidar 'lidar1': cannot open port '/dev/rplidar-1'" in out
    assert "natnet: last error:" in out

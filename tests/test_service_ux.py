"""The service as a person meets it: viewer trouble never touches the run, SIGTERM ends it
like Ctrl-C, missing devices are named at once, the status line, one-line errors for bad
options, long sessions split their raw log and replay the parts, memory stays bounded."""

import io
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from hilloc.cli import main
from hilloc.config import load_calibration, load_hardware
from hilloc.evaluation.truth import GroundTruth
from hilloc.frames import MocapFrame, RigidBodyPose
from hilloc.live.recording import CONFIG_TOPIC, ReadReport, read_recording
from hilloc.live.rerun_sink import viewer_reachable
from hilloc.live.service import replay, run_live
from hilloc.live.status import StatusLine, name_lidars

ROOT = Path(__file__).resolve().parents[1]
HARDWARE, CALIBRATION = ROOT / "hardware" / "lab.toml", ROOT / "calibration" / "lab.toml"


def free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def hilloc(*args: str, env: dict | None = None, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "hilloc.cli", *args], capture_output=True, text=True,
                          timeout=timeout, env={**os.environ, **(env or {})}, cwd=ROOT)  # fmt: skip


def steps_in(mcap: Path) -> tuple[list[dict], ReadReport]:
    report = ReadReport()
    steps = [m.payload for m in read_recording(mcap, report) if m.topic == "/estimate/step"]
    return steps, report


def test_an_unreachable_viewer_is_one_warning_and_never_touches_the_run(tmp_path):
    url = f"rerun+http://127.0.0.1:{free_port()}/proxy"  # nothing listens there
    assert viewer_reachable(url) is not None
    hardware = load_hardware(HARDWARE)
    calibration = load_calibration(CALIBRATION, hardware)
    out = io.StringIO()
    summary = run_live(hardware, calibration, HARDWARE.read_text(), CALIBRATION.read_text(), tmp_path, 6.0,
                       session="noviewer", viewer="connect", viewer_url=url, sim=True, out=out)  # fmt: skip
    text = out.getvalue()
    warnings = [line for line in text.splitlines() if line.startswith("warning:")]
    assert len(warnings) == 1 and url in warnings[0] and "recording to" in warnings[0]
    assert summary.steps > 0 and summary.marker_contained == summary.checked > 0, text
    assert "marker inside" in text  # the summary is printed
    steps, report = steps_in(tmp_path / "noviewer.mcap")
    assert report.error is None and len(steps) == summary.steps  # the raw log is complete, footer and all
    assert (tmp_path / "noviewer.rrd").stat().st_size > 10_000


def test_rerun_off_runs_without_a_recording(tmp_path):
    # 6 s: connecting and learning the background take the first 2 s or more
    result = hilloc("live", "--sim", "--duration", "6", "--viewer", "spawn", "--recordings", str(tmp_path),
                    "--session", "off", env={"RERUN": "off"})  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert "no .rrd recording" in result.stdout and "RERUN=off" in result.stdout
    steps, report = steps_in(tmp_path / "off.mcap")
    assert report.error is None and steps and not (tmp_path / "off.rrd").exists()


def test_sigterm_finishes_the_files_and_prints_the_summary(tmp_path):
    args = ["live", "--sim", "--duration", "120", "--viewer", "none", "--recordings", str(tmp_path), "--session", "t"]
    proc = subprocess.Popen([sys.executable, "-m", "hilloc.cli", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=ROOT)  # fmt: skip
    lines = []
    for line in proc.stdout:  # wait until the run is estimating
        lines.append(line)
        if line.startswith("live t "):
            break
    proc.send_signal(signal.SIGTERM)
    out, _ = proc.communicate(timeout=60)
    out = "".join(lines) + out
    assert "stopped by SIGTERM" in out and "marker inside" in out
    steps, report = steps_in(tmp_path / "t.mcap")
    assert report.error is None and steps  # the MCAP was finished (footer written)
    verify = subprocess.run(["rerun", "rrd", "verify", str(tmp_path / "t.rrd")], capture_output=True, timeout=120)
    assert verify.returncode == 0


class Timed(io.StringIO):
    """An output stream that notes when each line came."""

    def __init__(self) -> None:
        super().__init__()
        self.start = time.monotonic()
        self.lines: list[tuple[float, str]] = []

    def write(self, text: str) -> int:
        self.lines += [(time.monotonic() - self.start, line) for line in text.splitlines() if line]
        return super().write(text)


def test_missing_devices_are_named_within_2_s_while_retrying(tmp_path, monkeypatch):
    from hilloc.live import service

    hardware = load_hardware(HARDWARE)
    calibration = load_calibration(CALIBRATION, hardware)
    out = Timed()
    # 2 s from the service's start: when it opens the devices (setting up the sinks and loading
    # the compiled geometry come before, and take a loaded machine a second or more).
    started = []
    open_readers = service.open_readers
    monkeypatch.setattr(service, "open_readers",
                        lambda *args, **kw: started.append(time.monotonic() - out.start) or open_readers(*args, **kw))
    run_live(hardware, calibration, HARDWARE.read_text(), CALIBRATION.read_text(), tmp_path, 3.0,
             session="nothing", out=out)  # fmt: skip
    for name, says in (("lidar1", "cannot open port '/dev/rplidar-1'"), ("lidar3", "/dev/rplidar-3"),
                       ("optitrack", "did not answer")):  # fmt: skip
        said = [t for t, line in out.lines if line.startswith(f"{name}: ") and says in line]
        assert said and said[0] - started[0] < 2.0, (name, started, out.lines)
        assert "retrying" in next(line for _, line in out.lines if line.startswith(f"{name}: "))
    status = [line for _, line in out.lines if line.startswith("live nothing ")]
    assert status and "lidar1 DOWN" in status[-1] and "optitrack DOWN" in status[-1]


def test_the_status_line_on_a_terminal_and_off_it():
    class Terminal(io.StringIO):
        def isatty(self) -> bool:
            return True

    clock = iter(range(0, 1000, 2)).__next__
    plain = io.StringIO()
    line = StatusLine(plain, "live s", total=10, unit=" s", plain_every_s=5, clock=clock)
    for k in range(8):
        line.update(k, f"steps {k}")
    line.message("lidar1: connected")
    line.close()
    printed = plain.getvalue().splitlines()
    assert printed[0].startswith("live s ") and "lidar1: connected" in printed
    assert printed[-1] == "live s 7/10 s: steps 7"
    assert len(printed) < 8  # every few seconds, not every update
    terminal = Terminal()
    line = StatusLine(terminal, "live s", total=10)
    line.update(5, "steps 5")
    line.close()
    assert "live s" in terminal.getvalue() and "steps 5" in terminal.getvalue() and "50%" in terminal.getvalue()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--session", "../outside"], "--session '../outside': expected a plain name"),
        (["--session", "a/b"], "expected a plain name"),
        (["--sim-unplug", "lidar2:1:1"], "--sim-unplug unplugs an emulated lidar: it needs --sim"),
        (["--recordings", str(HARDWARE)], "a file, expected a folder"),
    ],
)
def test_bad_live_options_are_one_line_errors(args, message, capsys):
    assert main(["live", "--duration", "1", "--viewer", "none", *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]


@pytest.mark.parametrize("duration", ["0", "-3", "nan"])
def test_a_duration_that_is_not_positive_is_refused(duration, capsys):
    with pytest.raises(SystemExit) as e:
        main(["live", "--sim", "--duration", duration])
    assert e.value.code == 2 and "expected a positive number" in capsys.readouterr().err


def test_a_session_name_is_never_reused_silently(tmp_path, capsys):
    (tmp_path / "taken.mcap").write_bytes(b"an earlier session")
    assert main(["live", "--sim", "--duration", "1", "--viewer", "none", "--recordings", str(tmp_path),
                 "--session", "taken"]) == 2  # fmt: skip
    assert "already holds taken.mcap" in capsys.readouterr().err
    assert (tmp_path / "taken.mcap").read_bytes() == b"an earlier session"


def test_a_long_session_splits_its_raw_log_and_replay_takes_the_parts(tmp_path):
    hardware = load_hardware(HARDWARE)
    calibration = load_calibration(CALIBRATION, hardware)
    summary = run_live(hardware, calibration, HARDWARE.read_text(), CALIBRATION.read_text(), tmp_path, 8.0,
                       session="long", sim=True, log_part_bytes=300_000, rrd_part_s=3.0)  # fmt: skip
    assert len(summary.rrd_parts) >= 2 and summary.rrd_parts[1].name == "long-002.rrd"
    for part in summary.rrd_parts:  # each part opens on its own: the scene and the layout are in it
        assert {"/world/field", "/world/lidars/lidar2", "/world/robot/marker_set"} <= entities(part)
    assert any("more parts" in line for line in summary.lines())
    parts = summary.log_parts
    assert len(parts) >= 3 and parts[0] == tmp_path / "long.mcap" and parts[1].name == "long-002.mcap"
    for part in parts:
        messages = list(read_recording(part))
        assert messages[0].topic == CONFIG_TOPIC  # each part stands alone
        assert part.stat().st_size < 300_000 + 200_000  # bounded: a part ends after the message that fills it
    recorded = [s for p in parts for s in steps_in(p)[0]]
    replayed, computed, recorded_by_replay, report = replay(parts, tmp_path / "replay.rrd")
    assert report.error is None and computed == recorded == recorded_by_replay and len(computed) == summary.steps
    assert replayed.sink_drops == {"rerun": 0}  # offline: back-pressure, nothing dropped
    assert main(["replay", *map(str, parts), "--out", str(tmp_path / "cli.rrd")]) == 0


def entities(rrd: Path) -> set[str]:
    import warnings

    from rerun.chunk import RrdReader

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return {c.entity_path for c in RrdReader(rrd).stream()}


def test_memory_kept_by_a_long_run_is_bounded():
    truth = GroundTruth("robot", horizon_s=10.0)
    for k in range(120 * 600):  # ten minutes of OptiTrack at 120 Hz (moving: no frozen repeats)
        t = k / 120
        truth.add(MocapFrame(k, t, t, t, (RigidBodyPose("robot", 1, 1e-6 * k, 0.0, 0.0, 0.25, True, 1e-4),)))
    assert len(truth.times) <= 10 * 120 + 2 and truth.neighbours(599.5) is not None


def test_lidars_are_named_by_their_id_in_messages():
    ids = ("lidar1", "lidar2", "lidar3")
    assert name_lidars("sensor 2 heading emptied by sensor 0", ids) == "lidar3 heading emptied by lidar1"
    assert name_lidars("marker 0", ids) == "marker 0"

"""The transport's small parts: the [transport] table, key expressions, the scan's time bound
on disk, the bound's slack in the pipeline, a node refusing a lidar it does not know."""

from fractions import Fraction as F
from pathlib import Path

import numpy as np
import pytest

from hilloc.cli import main
from hilloc.config import ConfigError, load_calibration, load_hardware
from hilloc.frames import LidarScan
from hilloc.live.recording import RecordingError, decode_message, encode_message, scan_message, scan_topic
from hilloc.transport import keys

ROOT = Path(__file__).resolve().parents[1]
HARDWARE = ROOT / "hardware" / "lab.toml"
CALIBRATION = ROOT / "calibration" / "lab.toml"

TABLE = """
[transport]
lab_id = "li2023"
listen = ["tcp/127.0.0.1:7447"]
connect = ["tcp/10.0.0.2:7447", "udp/10.0.0.3:7447"]
clock_drift_ppm = 50
"""


def with_table(tmp_path, table: str) -> Path:
    path = tmp_path / "lab.toml"
    path.write_text(HARDWARE.read_text() + table)
    return path


def test_the_transport_table_loads_and_is_optional(tmp_path):
    assert load_hardware(HARDWARE).transport is None
    t = load_hardware(with_table(tmp_path, TABLE)).transport
    assert t.lab_id == "li2023" and t.listen == ("tcp/127.0.0.1:7447",)
    assert t.connect == ("tcp/10.0.0.2:7447", "udp/10.0.0.3:7447")
    assert (t.multicast_scouting, t.clock_drift_ppm, t.max_clock_bound_s) == (False, 50.0, 0.005)


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        ('clock_drift_ppm = 50\nendpoints = ["x"]', "transport.endpoints: unknown key; expected one of lab_id"),
        ('lab_id = "li 2023"', "transport.lab_id: expected an id of letters"),
        ('connect = ["10.0.0.2:7447"]', "transport.connect: expected a list of Zenoh endpoints"),
        ('clock_drift_ppm = -1', "transport.clock_drift_ppm: expected a drift rate in ppm >= 0, got -1"),
        ("clock_drift_ppm = 50\nmulticast_scouting = 1", "transport.multicast_scouting: expected true or false"),
    ],
)
def test_bad_transport_fields_are_named(tmp_path, edit, message):
    key = edit.split(" ")[0]
    table = "\n".join(edit if line.startswith(key) else line for line in TABLE.splitlines())
    if key not in TABLE:
        table = TABLE.replace("clock_drift_ppm = 50", edit)
    path = with_table(tmp_path, table)
    with pytest.raises(ConfigError) as e:
        load_hardware(path)
    assert str(e.value).startswith(f"{path}: ") and message in str(e.value), str(e.value)
    assert "\n" not in str(e.value)


def test_keys_round_trip_and_foreign_keys_are_told_apart():
    assert keys.parse_key(keys.scan_key("lab", "lidar2")) == keys.Key("lab", "lidar", "lidar2")
    assert keys.parse_key(keys.detections_key("lab", "l")) == keys.Key("lab", "lidar", "l")
    assert keys.parse_key(keys.mocap_key("other")) == keys.Key("other", "mocap", None)
    for foreign in ("hilloc/lab", "robots/lab/lidar/x/scan", "hilloc/lab/lidar/x/raw", "hilloc/lab/clock/mocap"):
        assert keys.parse_key(foreign) is None


def scan(bound: float = 0.0) -> LidarScan:
    n = 5
    return LidarScan("lidar1", "AB" * 16, 1.0, 1.1, 1e9, np.linspace(-1, 1, n), np.full(n, 2.0),
                     np.full(n, 40, dtype=np.uint8), np.linspace(1.0, 1.1, n), bound)  # fmt: skip


def test_the_time_bound_travels_with_the_scan_and_only_when_there_is_one():
    assert "time_bound_s" not in scan_message(scan())
    back = decode_message(scan_topic("lidar1"), encode_message(scan_message(scan(0.0015))), "wire")
    assert back.time_bound_s == 0.0015 and np.array_equal(back.sample_times_s, scan().sample_times_s)
    assert decode_message(scan_topic("lidar1"), encode_message(scan_message(scan())), "wire").time_bound_s == 0.0
    bad = {**scan_message(scan()), "time_bound_s": -1.0}
    with pytest.raises(RecordingError, match="field 'time_bound_s': expected a finite number >= 0"):
        decode_message(scan_topic("lidar1"), encode_message(bad), "wire")


def test_a_time_bound_becomes_motion_slack_in_the_estimator():
    from hilloc.live.pipeline import LabPipeline
    from hilloc.perception.bar_detector import BarDetection

    hardware = load_hardware(HARDWARE)
    calibration = load_calibration(CALIBRATION, hardware)
    v_max = F(calibration.max_speed_mps)
    detections = (BarDetection("lidar1", 0.3, 2.0, 5.0, 4), BarDetection("lidar1", 0.5, 2.5, 5.1, 4))

    def slack(bound_s: float) -> list[float]:
        pipeline = LabPipeline(hardware, calibration)
        seen = []
        update = pipeline.localizer.update
        pipeline.localizer.update = lambda measurement: seen.append(measurement) or update(measurement)
        pipeline._fold("lidar1", detections, bound_s)
        return [d.motion_slack_m for d in seen[0][0]]

    bounded = slack(0.002)
    # The marker may have moved v_max (gap to the newest detection + the clock bound): exactly.
    assert F(bounded[1]) >= v_max * F(0.002) and F(bounded[0]) >= v_max * (F(5.1) - F(5.0) + F(0.002))
    # Without a clock bound: v_max times the gap, bounded above by a few ulps of the times only.
    older, newest = slack(0.0)
    assert v_max * (F(5.1) - F(5.0)) <= F(older) <= v_max * (F(5.1) - F(5.0)) + F(1e-14)
    assert 0 <= newest <= 1e-14


def test_a_node_refuses_a_lidar_the_hardware_file_does_not_list(capsys):
    code = main(["node", "lidar", "--id", "lidar9", "--hardware", str(HARDWARE), "--lab", "lab",
                 "--connect", "tcp/127.0.0.1:9"])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2 and "no lidar 'lidar9'; configured: lidar1, lidar2, lidar3" in err
    code = main(["node", "natnet", "--hardware", str(HARDWARE)])
    assert code == 2 and "give --lab and --connect, or a [transport] table" in capsys.readouterr().err


def test_detections_carry_their_bound_on_disk_and_into_the_slack():
    from hilloc.live.pipeline import LabPipeline
    from hilloc.live.recording import detections_message, detections_topic
    from hilloc.perception.bar_detector import BarDetection

    found = [BarDetection("lidar1", 0.3, 2.0, 5.0, 4, time_bound_s=0.001), BarDetection("lidar1", 0.4, 2.2, 5.0, 4)]
    message = detections_message("lidar1", 5.0, found)
    assert "time_bound_s" in message["detections"][0] and "time_bound_s" not in message["detections"][1]
    _, _, back = decode_message(detections_topic("lidar1"), encode_message(message), "wire")
    assert back == found
    hardware = load_hardware(HARDWARE)
    calibration = load_calibration(CALIBRATION, hardware)
    pipeline = LabPipeline(hardware, calibration)
    seen = []
    update = pipeline.localizer.update
    pipeline.localizer.update = lambda measurement: seen.append(measurement) or update(measurement)
    pipeline.fold("lidar1", found)
    # The batch's largest bound for every detection of it: v_max * 1 ms, rounded up.
    assert all(F(d.motion_slack_m) >= F(calibration.max_speed_mps) * F(0.001) for d in seen[0][0])


def test_live_over_zenoh_without_a_transport_table_says_so(capsys, tmp_path):
    code = main(["live", "--transport", "zenoh", "--duration", "1", "--hardware", str(HARDWARE),
                 "--recordings", str(tmp_path)])  # fmt: skip
    assert code == 2 and "transport: missing; --transport zenoh needs a [transport] table" in capsys.readouterr().err

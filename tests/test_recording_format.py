"""docs/recording-format.md is a contract: a log written from that page alone, with the
``mcap`` library and none of hilloc's code, replays (and its steps hold the truth).

The writer below uses only the standard library and ``mcap``: chunked and zstd-compressed
(the library's defaults, which the page says are read), log and publish times left at 0
(the page says replay follows file order), bearings in [0, 2 pi) (the page allows any), a
detections-only log with ground truth at 10 Hz, ``/config`` stamped as the page says.
"""

from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path

from mcap.writer import Writer

from hilloc.cli import main

HARDWARE = Path("hardware/lab.toml").read_text()
CALIBRATION = Path("calibration/lab.toml").read_text()


def export(path: Path, seconds: float = 30.0) -> int:
    """The robot on a 0.3 m circle at 0.05 m/s, seen by the three lidars at their calibrated
    poses with small errors; returns the number of detection messages."""
    lidars = tomllib.loads(CALIBRATION)["lidars"]
    body = tomllib.loads(HARDWARE)["natnet"]["robot_body"]

    def robot(t: float) -> tuple[float, float]:
        a = 0.05 / 0.3 * t
        return 0.15 + 0.3 * math.cos(a), -0.65 + 0.3 * math.sin(a)

    with open(path, "wb") as f:
        writer = Writer(f)
        writer.start(profile="exporter", library="a tool of another lab")
        schema = writer.register_schema("json-object", "jsonschema", b'{"type": "object"}')
        channels: dict[str, int] = {}

        def put(topic: str, message: dict) -> None:
            if topic not in channels:
                channels[topic] = writer.register_channel(topic, "json", schema)
            writer.add_message(channels[topic], log_time=0, data=json.dumps(message).encode(), publish_time=0)

        put("/config", {"format_version": 1, "hardware_toml": HARDWARE, "calibration_toml": CALIBRATION,
                        "session": "exported"})  # fmt: skip
        events = [(k * 0.1, "truth", None) for k in range(int(seconds * 10) + 1)]
        events += [(0.05 + 0.18 * k + 0.06 * i, "lidar", i) for k in range(int(seconds / 0.18) - 1) for i in range(3)]
        sent = 0
        for number, (t, kind, i) in enumerate(sorted(events, key=lambda e: e[0])):
            time_s = 500.0 + t
            x, y = robot(t)
            if kind == "truth":
                pose = {"name": body, "body_id": 1, "x_m": x, "y_m": y, "heading_rad": 0.0, "height_m": 0.2,
                        "tracking_valid": True, "mean_error_m": 0.0003}  # fmt: skip
                put("/mocap/frame", {"frame_number": number, "server_time_s": t, "t_received_s": time_s,
                                     "wall_time_s": 1.7e9 + t, "bodies": [pose]})  # fmt: skip
                continue
            lidar = lidars[i]
            heading = math.radians(lidar["heading_deg"])
            error = 0.5 * math.sin(7.0 * t + i)  # half the bounds, either sign
            bearing = math.atan2(y - lidar["y_m"], x - lidar["x_m"]) - heading
            bearing = (bearing + error * math.radians(lidar["bearing_bound_deg"])) % (2 * math.pi)
            distance = math.hypot(x - lidar["x_m"], y - lidar["y_m"]) + error * lidar["range_bound_m"]
            put(f"/lidar/{lidar['id']}/detections", {"lidar_id": lidar["id"], "time_s": time_s, "detections": [
                {"bearing_rad": bearing, "range_m": distance, "time_s": time_s, "samples": 4}]})  # fmt: skip
            sent += 1
        writer.finish()
    return sent


def test_a_log_written_from_the_doc_alone_replays(tmp_path):
    log = tmp_path / "exported.mcap"
    sent = export(log)
    summary_file = tmp_path / "summary.json"
    code = main(["replay", str(log), "--out", str(tmp_path / "exported.rrd"), "--summary-json", str(summary_file)])
    assert code == 0
    summary = json.loads(summary_file.read_text())
    assert summary["steps"] == sent > 400
    assert summary["empty_sets"] == 0 and summary["too_late"] == 0
    # Truth at 10 Hz, v_max 0.1 m/s: the reachable set decides most steps, and they hold.
    assert summary["checked"] > 0.8 * sent
    assert summary["contained"] == summary["checked"] == summary["body_contained"]

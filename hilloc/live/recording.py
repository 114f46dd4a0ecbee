"""Raw recordings: every frame and the config in force, in an MCAP file (docs/recording-format.md).

MCAP is the log container Foxglove and ROS 2 read. Messages are JSON (schema encoding
``jsonschema``), readable by any tool and exact: Python writes floats with ``repr``, so a
replay reads back the very numbers the live run used. Records are written unchunked and
the file is flushed at least every ``flush_every_s``, so a killed process loses at most
that much; a reader of such a file (no footer) stops at the last complete record and says
how many bytes it could not read. Nothing here unpickles anything.
"""

from __future__ import annotations

import json
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import numpy as np
from mcap.exceptions import McapError
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from hilloc.devices.frames import LidarScan, MocapFrame, RigidBodyPose
from hilloc.perception.bar_detector import BarDetection

FORMAT_VERSION = 1
CONFIG_TOPIC = "/config"
MOCAP_TOPIC = "/mocap/frame"
STEP_TOPIC = "/estimate/step"


def scan_topic(lidar_id: str) -> str:
    return f"/lidar/{lidar_id}/scan"


def detections_topic(lidar_id: str) -> str:
    return f"/lidar/{lidar_id}/detections"


def _schema(title: str) -> bytes:
    return json.dumps({"title": title, "type": "object"}).encode()


class RecordingWriter:
    """Writes one session's raw log incrementally."""

    def __init__(self, path: Path | str, flush_every_s: float = 0.5) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file: IO[bytes] = open(self.path, "wb")  # noqa: SIM115 - closed in close()
        self._writer = Writer(self._file, use_chunking=False, compression=CompressionType.NONE)
        self._writer.start(profile="hilloc", library=f"hilloc recording v{FORMAT_VERSION}")
        self._channels: dict[str, int] = {}
        self._schemas: dict[str, int] = {}
        self._sequence = 0
        self._flush_every_s = flush_every_s
        self._last_flush = time.monotonic()
        self.messages = 0

    def _channel(self, topic: str, schema: str) -> int:
        if topic not in self._channels:
            if schema not in self._schemas:
                self._schemas[schema] = self._writer.register_schema(schema, "jsonschema", _schema(schema))
            self._channels[topic] = self._writer.register_channel(topic, "json", self._schemas[schema])
        return self._channels[topic]

    def _write(self, topic: str, schema: str, message: dict[str, Any], time_s: float) -> None:
        self._sequence += 1
        stamp = int(time_s * 1e9)
        data = json.dumps(message, separators=(",", ":"), allow_nan=True).encode()
        self._writer.add_message(self._channel(topic, schema), int(time.time() * 1e9), data, stamp, self._sequence)
        self.messages += 1
        now = time.monotonic()
        if now - self._last_flush >= self._flush_every_s:
            self._file.flush()
            self._last_flush = now

    @property
    def bytes_written(self) -> int:
        return self._file.tell()

    def config(self, hardware_toml: str, calibration_toml: str, extra: dict[str, Any] | None = None) -> None:
        self._write(CONFIG_TOPIC, "hilloc.Config", {
            "format_version": FORMAT_VERSION, "hardware_toml": hardware_toml,
            "calibration_toml": calibration_toml, **(extra or {}),
        }, time.monotonic())  # fmt: skip
        self._file.flush()

    def scan(self, scan: LidarScan) -> None:
        self._write(scan_topic(scan.lidar_id), "hilloc.LidarScan", {
            "lidar_id": scan.lidar_id, "serial": scan.serial, "t_start_s": scan.t_start_s,
            "t_end_s": scan.t_end_s, "wall_time_s": scan.wall_time_s,
            "angles_rad": scan.angles_rad.tolist(), "ranges_m": scan.ranges_m.tolist(),
            "quality": scan.quality.tolist(), "sample_times_s": scan.sample_times_s.tolist(),
        }, scan.t_end_s)  # fmt: skip

    def mocap(self, frame: MocapFrame) -> None:
        self._write(MOCAP_TOPIC, "hilloc.MocapFrame", {
            "frame_number": frame.frame_number, "server_time_s": frame.server_time_s,
            "t_received_s": frame.t_received_s, "wall_time_s": frame.wall_time_s,
            "bodies": [b.__dict__ for b in frame.bodies],
        }, frame.t_received_s)  # fmt: skip

    def detections(self, lidar_id: str, time_s: float, detections: list[BarDetection]) -> None:
        self._write(detections_topic(lidar_id), "hilloc.Detections", {
            "lidar_id": lidar_id, "time_s": time_s,
            "detections": [{"bearing_rad": d.bearing_rad, "range_m": d.range_m, "time_s": d.time_s,
                            "samples": d.samples} for d in detections],
        }, time_s)  # fmt: skip

    def step(self, message: dict[str, Any], time_s: float) -> None:
        self._write(STEP_TOPIC, "hilloc.Step", message, time_s)

    def close(self) -> None:
        self._writer.finish()
        self._file.close()


@dataclass(frozen=True)
class RecordedMessage:
    topic: str
    publish_time_s: float
    payload: Any  # a LidarScan, MocapFrame, (lidar_id, [BarDetection]) or a dict


@dataclass
class ReadReport:
    messages: int = 0
    unreadable_bytes: int = 0
    error: str | None = None


def read_recording(path: Path | str, report: ReadReport | None = None) -> Iterator[RecordedMessage]:
    """The messages of a raw log in file order. A log cut short (the recorder was killed)
    yields everything up to its last complete record and notes the rest in ``report``."""
    path = Path(path)
    report = report if report is not None else ReadReport()
    channels: dict[int, str] = {}
    size = path.stat().st_size
    with open(path, "rb") as f:
        reader = StreamReader(f, skip_magic=False)
        try:
            for record in reader.records:
                if isinstance(record, Channel):
                    channels[record.id] = record.topic
                elif isinstance(record, Message):
                    topic = channels.get(record.channel_id)
                    if topic is None:
                        raise McapError(f"message on unknown channel {record.channel_id}")
                    report.messages += 1
                    yield RecordedMessage(topic, record.publish_time / 1e9, _decode(topic, record.data, path))
                elif isinstance(record, Schema):
                    continue
        except (McapError, EOFError, ValueError) as e:
            position = f.tell()
            report.unreadable_bytes = max(0, size - position)
            report.error = f"{path}: stopped at byte {position} of {size}: {e}"


def _decode(topic: str, data: bytes, path: Path) -> Any:
    try:
        m = json.loads(data)
    except json.JSONDecodeError as e:
        raise ValueError(f"{path}: message on {topic} is not JSON: {e}") from e
    if topic.endswith("/scan"):
        return LidarScan(
            lidar_id=m["lidar_id"], serial=m["serial"], t_start_s=m["t_start_s"], t_end_s=m["t_end_s"],
            wall_time_s=m["wall_time_s"], angles_rad=np.asarray(m["angles_rad"], dtype=float),
            ranges_m=np.asarray(m["ranges_m"], dtype=float), quality=np.asarray(m["quality"], dtype=np.uint8),
            sample_times_s=np.asarray(m["sample_times_s"], dtype=float),
        )  # fmt: skip
    if topic == MOCAP_TOPIC:
        bodies = tuple(RigidBodyPose(**b) for b in m["bodies"])
        return MocapFrame(m["frame_number"], m["server_time_s"], m["t_received_s"], m["wall_time_s"], bodies)
    if topic.endswith("/detections"):
        return m["lidar_id"], m["time_s"], [BarDetection(m["lidar_id"], **d) for d in m["detections"]]
    return m

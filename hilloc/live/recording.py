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
import math
import struct
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import numpy as np
from mcap.exceptions import McapError
from mcap.records import Channel, Message
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from hilloc.frames import LidarScan, MocapFrame, RigidBodyPose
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


def scan_message(scan: LidarScan) -> dict[str, Any]:
    """A scan as the raw log and the wire (hilloc/transport) carry it."""
    message = {
        "lidar_id": scan.lidar_id, "serial": scan.serial, "t_start_s": scan.t_start_s,
        "t_end_s": scan.t_end_s, "wall_time_s": scan.wall_time_s,
        "angles_rad": scan.angles_rad.tolist(), "ranges_m": scan.ranges_m.tolist(),
        "quality": scan.quality.tolist(), "sample_times_s": scan.sample_times_s.tolist(),
        "ends_revolution": scan.ends_revolution,
    }  # fmt: skip
    if scan.time_bound_s:
        message["time_bound_s"] = scan.time_bound_s
    return message


def mocap_message(frame: MocapFrame) -> dict[str, Any]:
    return {
        "frame_number": frame.frame_number, "server_time_s": frame.server_time_s,
        "t_received_s": frame.t_received_s, "wall_time_s": frame.wall_time_s,
        "bodies": [b.__dict__ for b in frame.bodies],
    }  # fmt: skip


def detections_message(lidar_id: str, time_s: float, detections: list[BarDetection]) -> dict[str, Any]:
    return {
        "lidar_id": lidar_id, "time_s": time_s,
        "detections": [{"bearing_rad": d.bearing_rad, "range_m": d.range_m, "time_s": d.time_s,
                        "samples": d.samples, **({"time_bound_s": d.time_bound_s} if d.time_bound_s else {})}
                       for d in detections],
    }  # fmt: skip


def encode_message(message: dict[str, Any]) -> bytes:
    """JSON with Python's exact float repr (NaN allowed: a lost rigid body's pose)."""
    return json.dumps(message, separators=(",", ":"), allow_nan=True).encode()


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
        data = encode_message(message)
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
        self._write(scan_topic(scan.lidar_id), "hilloc.LidarScan", scan_message(scan), scan.t_end_s)

    def mocap(self, frame: MocapFrame) -> None:
        self._write(MOCAP_TOPIC, "hilloc.MocapFrame", mocap_message(frame), frame.t_received_s)

    def detections(self, lidar_id: str, time_s: float, detections: list[BarDetection]) -> None:
        self._write(detections_topic(lidar_id), "hilloc.Detections", detections_message(lidar_id, time_s, detections),
                    time_s)  # fmt: skip

    def step(self, message: dict[str, Any], time_s: float) -> None:
        self._write(STEP_TOPIC, "hilloc.Step", message, time_s)

    def close(self) -> None:
        self._writer.finish()
        self._file.close()


class RecordingError(ValueError):
    """A raw log that does not hold what docs/recording-format.md says: one line naming the
    file, the record's byte offset, the topic and the field."""


@dataclass(frozen=True)
class RecordedMessage:
    topic: str
    publish_time_s: float
    payload: Any  # a LidarScan, MocapFrame, (lidar_id, time_s, [BarDetection]) or a dict
    offset: int = 0  # byte offset of the record (of its chunk, in a chunked file)


@dataclass
class ReadReport:
    messages: int = 0
    unreadable_bytes: int = 0
    error: str | None = None  # why reading stopped before the end, if it did


_MAGIC_BYTES = 8


def read_recording(path: Path | str, report: ReadReport | None = None) -> Iterator[RecordedMessage]:
    """The messages of a raw log in file order, each validated against the format (a
    ``RecordingError`` names what is wrong). A log cut short (the recorder was killed) yields
    everything up to its last complete record and notes why it stopped in ``report``."""
    path = Path(path)
    report = report if report is not None else ReadReport()
    channels: dict[int, str] = {}
    size = path.stat().st_size
    with open(path, "rb") as f:
        reader = StreamReader(f, skip_magic=False)
        start = end = _MAGIC_BYTES
        try:
            for record in reader.records:
                position = f.tell()
                if position != end:
                    start, end = end, position
                if isinstance(record, Channel):
                    channels[record.id] = record.topic
                elif isinstance(record, Message):
                    topic = channels.get(record.channel_id)
                    if topic is None:
                        raise RecordingError(f"{path}: byte {start}: message on channel {record.channel_id}, "
                                             "which no channel record declared before it")  # fmt: skip
                    payload = decode_message(topic, record.data, f"{path}: byte {start}: {topic}")
                    report.messages += 1
                    yield RecordedMessage(topic, record.publish_time / 1e9, payload, start)
        except RecordingError:
            raise
        except (McapError, EOFError, struct.error, ValueError) as e:
            position = f.tell()
            report.unreadable_bytes = max(0, size - end)
            reason = (
                "the file ends inside a record, with no footer (the recorder was stopped without closing it)"
                if isinstance(e, EOFError) or position >= size
                else f"a record that does not parse ({type(e).__name__}: {e})"
            )
            report.error = f"{path}: stopped at byte {end} of {size}: {reason}"


# ----- validation: every field the format requires, with its type --------------------------
def _fail(where: str, field: str, expected: str, got: Any) -> RecordingError:
    shown = repr(got)
    return RecordingError(f"{where}: field {field!r}: expected {expected}, got {shown[:60]}")


def _get(m: dict, key: str, where: str) -> Any:
    if key not in m:
        raise RecordingError(f"{where}: field {key!r} is missing")
    return m[key]


def _text(m: dict, key: str, where: str) -> str:
    value = _get(m, key, where)
    if not isinstance(value, str):
        raise _fail(where, key, "a string", value)
    return value


def _integer(m: dict, key: str, where: str, low: int | None = None) -> int:
    value = _get(m, key, where)
    if isinstance(value, bool) or not isinstance(value, int) or (low is not None and value < low):
        raise _fail(where, key, "a whole number" + (f" >= {low}" if low is not None else ""), value)
    return value


def _flag(m: dict, key: str, where: str) -> bool:
    value = _get(m, key, where)
    if not isinstance(value, bool):
        raise _fail(where, key, "true or false", value)
    return value


def _number(m: dict, key: str, where: str, finite: bool = True) -> float:
    value = _get(m, key, where)
    if isinstance(value, bool) or not isinstance(value, int | float) or (finite and not math.isfinite(value)):
        raise _fail(where, key, "a finite number" if finite else "a number", value)
    return float(value)


def _array(m: dict, key: str, where: str, dtype, length: int | None = None) -> np.ndarray:
    value = _get(m, key, where)
    if not isinstance(value, list) or any(isinstance(v, bool) or not isinstance(v, int | float) for v in value):
        raise _fail(where, key, "a list of numbers", value)
    out = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(out)):
        raise _fail(where, key, "finite numbers", value)
    if length is not None and len(out) != length:
        raise _fail(where, key, f"{length} values, as many as angles_rad", f"{len(out)} values")
    return out.astype(dtype)


def _objects(m: dict, key: str, where: str) -> list[dict]:
    value = _get(m, key, where)
    if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
        raise _fail(where, key, "a list of objects", value)
    return value


def _wrapped(angles: np.ndarray) -> np.ndarray:
    """Angles into (-pi, pi] (those already there are kept bit for bit)."""
    outside = np.abs(angles) > math.pi
    if outside.any():
        angles = angles.copy()
        angles[outside] = np.remainder(angles[outside] + math.pi, 2 * math.pi) - math.pi
    return angles


def _scan(m: dict, where: str) -> LidarScan:
    angles = _array(m, "angles_rad", where, float)
    return LidarScan(
        lidar_id=_text(m, "lidar_id", where), serial=_text(m, "serial", where),
        t_start_s=_number(m, "t_start_s", where), t_end_s=_number(m, "t_end_s", where),
        wall_time_s=_number(m, "wall_time_s", where), angles_rad=_wrapped(angles),
        ranges_m=_array(m, "ranges_m", where, float, len(angles)),
        quality=_array(m, "quality", where, np.uint8, len(angles)),
        sample_times_s=_array(m, "sample_times_s", where, float, len(angles)),
        time_bound_s=_bound(m, "time_bound_s", where),
        ends_revolution=_flag(m, "ends_revolution", where) if "ends_revolution" in m else True,
    )  # fmt: skip


def _bound(m: dict, key: str, where: str) -> float:
    """An optional half-width >= 0 (0 when absent)."""
    if key not in m:
        return 0.0
    value = _number(m, key, where)
    if value < 0:
        raise _fail(where, key, "a finite number >= 0", value)
    return value


def _mocap(m: dict, where: str) -> MocapFrame:
    bodies = []
    for k, b in enumerate(_objects(m, "bodies", where)):
        at = f"{where}: bodies[{k}]"
        # A pose may be NaN (Motive lost the body): the truth filter leaves it out, counted.
        bodies.append(RigidBodyPose(
            name=_text(b, "name", at), body_id=_integer(b, "body_id", at),
            x_m=_number(b, "x_m", at, finite=False), y_m=_number(b, "y_m", at, finite=False),
            heading_rad=_number(b, "heading_rad", at, finite=False), height_m=_number(b, "height_m", at, finite=False),
            tracking_valid=_flag(b, "tracking_valid", at), mean_error_m=_number(b, "mean_error_m", at, finite=False),
        ))  # fmt: skip
    return MocapFrame(_integer(m, "frame_number", where), _number(m, "server_time_s", where, finite=False),
                      _number(m, "t_received_s", where), _number(m, "wall_time_s", where), tuple(bodies))  # fmt: skip


def _detections(m: dict, where: str) -> tuple[str, float, list[BarDetection]]:
    lidar_id = _text(m, "lidar_id", where)
    found = []
    for k, d in enumerate(_objects(m, "detections", where)):
        at = f"{where}: detections[{k}]"
        found.append(BarDetection(lidar_id, _number(d, "bearing_rad", at), _number(d, "range_m", at),
                                  _number(d, "time_s", at), _integer(d, "samples", at, low=1),
                                  time_bound_s=_bound(d, "time_bound_s", at)))  # fmt: skip
    return lidar_id, _number(m, "time_s", where), found


def _config(m: dict, where: str) -> dict:
    version = _integer(m, "format_version", where)
    if version != FORMAT_VERSION:
        raise _fail(where, "format_version", f"{FORMAT_VERSION} (the version this hilloc reads)", version)
    _text(m, "hardware_toml", where)
    _text(m, "calibration_toml", where)
    if "sim" in m:
        _flag(m, "sim", where)
    return m


def _step(m: dict, where: str) -> dict:
    _integer(m, "step", where)
    _text(m, "lidar_id", where)
    _number(m, "time_s", where)
    _flag(m, "ok", where)
    return m


def decode_message(topic: str, data: bytes, where: str) -> Any:
    """One message's payload, validated; ``where`` starts every error ("file: byte N: topic")."""
    try:
        m = json.loads(data)
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise RecordingError(f"{where}: not JSON: {e}") from None
    if not isinstance(m, dict):
        raise RecordingError(f"{where}: expected a JSON object, got {type(m).__name__}")
    if topic == CONFIG_TOPIC:
        return _config(m, where)
    if topic == MOCAP_TOPIC:
        return _mocap(m, where)
    if topic == STEP_TOPIC:
        return _step(m, where)
    if topic.startswith("/lidar/") and topic.endswith("/scan"):
        return _scan(m, where)
    if topic.startswith("/lidar/") and topic.endswith("/detections"):
        return _detections(m, where)
    return m

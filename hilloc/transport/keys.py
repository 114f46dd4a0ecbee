"""The key expressions hilloc publishes under (docs/recording-format.md, "On the wire").

``hilloc/<lab>/lidar/<id>/scan`` and ``.../detections`` carry one raw-log message each,
``hilloc/<lab>/mocap/frame`` one ``/mocap/frame`` message; ``hilloc/<lab>/clock/<node>``
is each node's clock queryable (``lidar/<id>`` or ``mocap``). A sample's attachment is the
publishing node's clock id, so a restarted node's stamps are never read with the old offset.
"""

from __future__ import annotations

from dataclasses import dataclass

ROOT = "hilloc"


def scan_key(lab: str, lidar_id: str) -> str:
    return f"{ROOT}/{lab}/lidar/{lidar_id}/scan"


def detections_key(lab: str, lidar_id: str) -> str:
    return f"{ROOT}/{lab}/lidar/{lidar_id}/detections"


def mocap_key(lab: str) -> str:
    return f"{ROOT}/{lab}/mocap/frame"


def clock_key(lab: str, node: str) -> str:
    """``node``: ``lidar/<id>`` or ``mocap``."""
    return f"{ROOT}/{lab}/clock/{node}"


@dataclass(frozen=True)
class Key:
    """A hilloc key taken apart: its lab, kind (``lidar``, ``mocap``, ``clock``) and device id."""

    lab: str
    kind: str
    device: str | None


def parse_key(key: str) -> Key | None:
    """The parts of a hilloc key, or None for a key outside hilloc's scheme."""
    parts = key.split("/")
    if len(parts) < 4 or parts[0] != ROOT:
        return None
    if parts[2] == "lidar" and len(parts) == 5 and parts[4] in ("scan", "detections"):
        return Key(parts[1], "lidar", parts[3])
    if parts[2] == "mocap" and len(parts) == 4 and parts[3] == "frame":
        return Key(parts[1], "mocap", None)
    return None

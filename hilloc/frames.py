"""Typed, timestamped frames: what device readers hand downstream (SI units, CCW angles).

Times are host ``time.monotonic()`` seconds (``t_*_s``) plus wall-clock seconds for
the record (``wall_time_s``). Lidar samples are stamped when their bytes arrive (back-dated
by their position in the read at the baud rate); a read returns within 5 ms, so stamps run
up to ~5 ms late, plus the USB latency: a constant part is the clock offset calibration
fits, the rest is under a millimetre of robot motion at 0.1 m/s.

Each lidar sample keeps its own time: a revolution takes ~180 ms, in which the robot moves
up to 1.8 cm, so a detection must carry the time of its own samples, not the scan's.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np


@dataclass(frozen=True)
class LidarScan:
    """One full revolution of one lidar, invalid samples (distance 0) already dropped; or,
    streamed as the samples arrive, a *sector* of one (``ends_revolution``: False until the
    sector that closes its revolution)."""

    lidar_id: str
    serial: str
    t_start_s: float
    t_end_s: float
    wall_time_s: float
    angles_rad: np.ndarray  # lidar frame, counter-clockwise, in (-pi, pi]
    ranges_m: np.ndarray
    quality: np.ndarray
    sample_times_s: np.ndarray
    # How far the sample times may be from the truth's clock beyond the calibrated offset: a
    # node's clock offset bound across hosts (hilloc/transport/clock.py), 0 for local readers.
    time_bound_s: float = 0.0
    ends_revolution: bool = True

    def __len__(self) -> int:
        return int(self.angles_rad.shape[0])


@dataclass(frozen=True)
class RigidBodyPose:
    """A motion-capture rigid body on the lab's floor plane: x, y in metres, heading CCW."""

    name: str
    body_id: int
    x_m: float
    y_m: float
    heading_rad: float
    height_m: float
    tracking_valid: bool
    mean_error_m: float


@dataclass(frozen=True)
class MocapFrame:
    """One motion-capture frame: its number, the server's timestamp, when it arrived."""

    frame_number: int
    server_time_s: float
    t_received_s: float
    wall_time_s: float
    bodies: tuple[RigidBodyPose, ...]

    def body(self, name: str) -> RigidBodyPose | None:
        return next((b for b in self.bodies if b.name == name), None)


def join_sectors(parts: list[LidarScan]) -> LidarScan:
    """The sectors of one revolution (in order, the last closing it) as one scan; its clock
    bound is the largest of theirs."""
    if len(parts) == 1:
        return parts[0]
    last = parts[-1]
    return replace(
        last, t_start_s=parts[0].t_start_s, wall_time_s=parts[0].wall_time_s,
        time_bound_s=max(p.time_bound_s for p in parts),
        **{name: np.concatenate([getattr(p, name) for p in parts])
           for name in ("angles_rad", "ranges_m", "quality", "sample_times_s")},
    )  # fmt: skip

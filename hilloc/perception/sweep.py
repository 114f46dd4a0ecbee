"""Streaming bar detection: clusters closed as the lidar's sweep passes them (pure, no I/O).

``detect_bars`` waits for a whole revolution; a ``SweepDetector`` takes the samples as
they arrive, in any chunks (a full scan is one chunk), and hands back each candidate of the
bar as soon as no later sample can belong to it:

- a sample is foreground by the same background test as ``detect_bars``;
- a foreground sample joins the open cluster when it is within reach (``_reach``) of the
  cluster's newest sample, else it closes that cluster and opens one of its own;
- the open cluster is closed when the sweep has passed its newest sample by more than the
  angle any later sample of the same bar could still be at: asin(reach / r) plus twice the
  bearing noise and one sample spacing. (A point at angle delta <= pi/2 from a sample at
  range r is at least r sin(delta) from it, and the reach only grows with the range, so a
  later sample further round than asin(reach / r) could not join the cluster.)

A closed cluster goes through the same size gate and split as a scan's (``_bar_parts``),
and each part becomes a ``BarDetection`` with the mean time of its own samples and its
newest sample's time. The output depends only on the order of the samples, never on how
they were chunked. The sweep's direction (an A1 turns clockwise) is learned from the
samples: the sign of their accumulated angle change. How far the sweep has turned
(``swept_rad``) is that accumulated change, net: the sample angles jitter back and forth
within the bearing noise, and summing only the forward steps would count that jitter as
sweep (review 6: ~6 % more than the head turned, at +-1 deg noise on samples 1 deg apart).
The net turn is the head's within twice the noise (its first and newest sample's).

A break in the sweep (no valid sample for ``MAX_GAP_S``) restarts it: the open cluster and
the candidates closed in the same call before the break are dropped (never folded in), and
``restarts`` / ``restarted_at_rad`` (``_s``, ``_angle_rad``) tell the caller that the pass it
was collecting is cut, and where, when and at which angle the sweep took up again.
"""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np

from hilloc.frames import LidarScan
from hilloc.perception.bar_detector import (
    BackgroundModel,
    BarDetection,
    DetectorConfig,
    _bar_parts,
    _reach,
    foreground_mask,
)

#: The widest spacing of consecutive samples assumed (as in ``_reach``).
SAMPLE_SPACING_RAD = math.radians(1.5)
#: A longer silence between two valid samples is a break in the sweep (an unplug, lost data),
#: not an empty stretch of room: 50 ms is a quarter turn or more at 5.5-10 Hz.
MAX_GAP_S = 0.05


def angular_reach(config: DetectorConfig, range_m: float) -> float:
    """How far (radians of sweep) past a bar sample at ``range_m`` another sample of the same
    bar can still be measured."""
    reach = _reach(config, range_m)
    spread = math.pi / 2 if reach >= range_m else math.asin(reach / range_m)
    return spread + 2 * config.bearing_noise_rad + SAMPLE_SPACING_RAD


class SweepDetector:
    """Candidates of the bar from one lidar's samples, each as soon as the sweep has passed it."""

    def __init__(self, lidar_id: str, background: BackgroundModel, config: DetectorConfig) -> None:
        self.lidar_id = lidar_id
        self.background = background
        self.config = config
        self.angle_rad: float | None = None  # the newest sample's (lidar frame)
        self.time_s: float | None = None  # the newest sample's
        self.swept_rad = 0.0  # net angle the sweep has turned through, in its own direction (|_turn|)
        self._turn = 0.0  # accumulated signed angle change: its sign is the sweep's direction
        self._open: list[tuple[float, float, float]] = []  # (angle, range, time) of the open cluster
        self._since_open_rad = 0.0  # sweep since the open cluster's newest sample
        self.restarts = 0  # breaks in the sweep so far
        self.restarted_at_rad = 0.0  # swept_rad at the last break
        self.restarted_at_s: float | None = None  # the time of the first sample after it
        self.restarted_at_angle_rad: float | None = None  # and its angle

    @property
    def direction(self) -> int:
        """+1 if the sweep turns counter-clockwise, -1 if clockwise (0 until known)."""
        return (self._turn > 0) - (self._turn < 0)

    @property
    def open_angles(self) -> list[float]:
        """Angles of the samples of the cluster not yet closed (empty when none is open)."""
        return [a for a, _, _ in self._open]

    def feed(self, scan: LidarScan) -> list[BarDetection]:
        """The candidates closed by these samples (the lidar's next ones), in the order closed."""
        return [d for closed in self.feed_blocks(scan, max(1, len(scan))) for d in closed]

    def feed_blocks(self, scan: LidarScan, block: int) -> Iterator[list[BarDetection]]:
        """``feed`` in blocks of at most ``block`` samples: after each block, the candidates it
        closed (the detector's state is then that of the samples so far)."""
        if len(scan) == 0:
            return
        foreground = foreground_mask(scan.angles_rad, scan.ranges_m, self.background, self.config).tolist()
        angles, ranges, times = scan.angles_rad.tolist(), scan.ranges_m.tolist(), scan.sample_times_s.tolist()
        for start in range(0, len(angles), block):
            stop = start + block
            yield self._feed(angles[start:stop], ranges[start:stop], times[start:stop], foreground[start:stop])

    def _feed(self, angles: list[float], ranges: list[float], times: list[float], foreground: list[bool]):
        closed: list[BarDetection] = []
        for a, r, t, fg in zip(angles, ranges, times, foreground, strict=True):
            if self.time_s is not None and t - self.time_s >= MAX_GAP_S:
                self._open, closed, self.angle_rad = [], [], None
                self.restarts += 1
                self.restarted_at_rad, self.restarted_at_s, self.restarted_at_angle_rad = self.swept_rad, t, a
            if self.angle_rad is not None:
                step = math.remainder(a - self.angle_rad, 2 * math.pi)
                self._turn += step
                self.swept_rad = abs(self._turn)
                self._since_open_rad += step * self.direction
            self.angle_rad, self.time_s = a, t
            if self._open and self._since_open_rad > angular_reach(self.config, self._open[-1][1]):
                closed += self._close()
            if not fg:
                continue
            if self._open and not self._joins(a, r):
                closed += self._close()
            self._open.append((a, r, t))
            self._since_open_rad = 0.0
        return closed

    def _joins(self, a: float, r: float) -> bool:
        a0, r0, _ = self._open[-1]
        gap = math.hypot(r * math.cos(a) - r0 * math.cos(a0), r * math.sin(a) - r0 * math.sin(a0))
        return gap <= _reach(self.config, min(r, r0))

    def _close(self) -> list[BarDetection]:
        members, self._open = self._open, []
        a0 = members[0][0]
        order = sorted(range(len(members)), key=lambda k: math.remainder(members[k][0] - a0, 2 * math.pi))
        angles = np.array([members[k][0] for k in order])
        ranges = np.array([members[k][1] for k in order])
        times = np.array([members[k][2] for k in order])
        out = []
        for part in _bar_parts(np.arange(len(order)), angles, ranges, self.config):
            a, r, t = angles[part], ranges[part], times[part]
            bearing = math.atan2(float(np.sin(a).mean()), float(np.cos(a).mean()))
            out.append(BarDetection(self.lidar_id, bearing, float(np.median(r)) + self.config.bar_radius_m,
                                    math.fsum(t.tolist()) / part.size, int(part.size),
                                    newest_sample_s=float(t.max())))  # fmt: skip
        return out

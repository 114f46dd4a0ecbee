"""From one lidar scan to detections of the robot's marker bar (pure functions, no I/O).

At ~1 deg between samples a bar a few centimetres thick at 1-2 m returns one
or two samples a revolution, often one, so everything here works from single
samples:

1. ``BackgroundModel``: the static scene as a high quantile (80 %) of the ranges in
   each bearing bin over learning scans. Whatever moves can only come *in front* of the
   static scene, so the far end of the ranges is the background even if a person or
   the robot crosses the bin in most learning scans (learn while the robot moves, or
   load a stored map with ``from_ranges``).
2. Foreground: samples nearer than every background bin within the bearing
   noise bound, by a margin.
3. Clusters of foreground samples, each within reach of the one taken before it, kept
   if no wider than a bar can look under the noise bounds. Samples join in the order they
   were taken, never by angle: a revolution's first and last samples are next to each other
   in angle but a revolution apart in time, and a bar at the seam is two passes, two
   detections each at its own time (review 9: one cluster of both had the mean time, where
   the bar was not).
4. Each cluster becomes a detection of the bar's *axis*: the surface samples
   are pushed back by the bar radius; its time is the mean of its own
   samples' times (never the scan's start or end).

Every candidate is reported: the estimator's latent correspondence sorts
out which (if any) is the marker.

Resolution, from the noise bounds: samples of one bar can lie 2R + 2 e_r +
D (2 e_a + 1.5 deg) apart (15 cm at D = 1 m with e_a = 1 deg, e_r = 2 cm), so
a bar nearer than that to another object forms one cluster with it, and
within e_a plus a bin of a nearer static object's bearing it is masked by
that object's background. Such scans may give no detection of the bar.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from hilloc.estimators.types import Detection
from hilloc.frames import LidarScan


@dataclass(frozen=True)
class BarDetection:
    """A candidate of the marker bar's axis in the lidar's frame (CCW bearing, metres)."""

    lidar_id: str
    bearing_rad: float
    range_m: float
    time_s: float  # the mean of its samples' times (summed exactly, so within 1 ulp)
    samples: int
    time_bound_s: float = field(default=0.0, kw_only=True)  # how far time_s may be off: a remote node's clock bound
    newest_sample_s: float | None = field(default=None, kw_only=True)  # its newest sample's time (None: not known)

    def as_detection(self) -> Detection:
        return Detection(self.bearing_rad, self.range_m)


@dataclass(frozen=True)
class DetectorConfig:
    """``bar_radius_m``: the marker bar; ``bearing_noise_rad`` / ``range_noise_m``: the
    per-sample noise the lidar is allowed (widens the foreground test and the size gate);
    ``margin_m``: how much nearer than the background a sample must be."""

    bar_radius_m: float = 0.02
    bearing_noise_rad: float = math.radians(1.0)
    range_noise_m: float = 0.02
    margin_m: float = 0.08
    min_range_m: float = 0.15
    bins: int = 360

    def __post_init__(self) -> None:
        for name in ("bar_radius_m", "bearing_noise_rad", "range_noise_m", "margin_m", "min_range_m"):
            if getattr(self, name) < 0:
                raise ValueError(f"DetectorConfig.{name} must be >= 0, got {getattr(self, name)}")
        if self.bins < 8:
            raise ValueError(f"DetectorConfig.bins must be >= 8, got {self.bins}")


class BackgroundModel:
    """Range of the static scene per bearing bin (inf where nothing ever returned)."""

    #: The quantile of a bin's ranges taken as the background.
    QUANTILE = 0.8

    def __init__(self, bins: int = 360) -> None:
        self.bins = bins
        self._samples: list[list[float]] = [[] for _ in range(bins)]
        self._ranges: np.ndarray | None = None
        self.scans_learned = 0

    @classmethod
    def from_ranges(cls, ranges_m: np.ndarray) -> BackgroundModel:
        """A stored map: one background range per bin, bins evenly over (-pi, pi]."""
        model = cls(len(ranges_m))
        model._ranges = np.asarray(ranges_m, dtype=float)
        return model

    def _bin(self, angles: np.ndarray) -> np.ndarray:
        return (np.floor((np.asarray(angles) + math.pi) / (2 * math.pi) * self.bins).astype(int)) % self.bins

    def learn(self, scan: LidarScan) -> None:
        """Learn a scan's samples; a sector streamed as it arrives counts as a scan learned
        once its revolution ends (``LidarScan.ends_revolution``)."""
        for b, r in zip(self._bin(scan.angles_rad), scan.ranges_m, strict=True):
            self._samples[b].append(float(r))
        self._ranges = None
        self.scans_learned += scan.ends_revolution

    @property
    def ranges_m(self) -> np.ndarray:
        if self._ranges is None:
            self._ranges = np.array([np.quantile(s, self.QUANTILE) if s else math.inf for s in self._samples])
        return self._ranges

    def nearest_within(self, angles: np.ndarray, slack_rad: float) -> np.ndarray:
        """For each angle, the nearest background range over the bins within +-slack."""
        ranges = self.ranges_m
        reach = int(math.ceil(slack_rad / (2 * math.pi / self.bins)))
        centre = self._bin(angles)
        offsets = np.arange(-reach, reach + 1)
        return ranges[(centre[:, None] + offsets[None, :]) % self.bins].min(axis=1)


def detect_bars(scan: LidarScan, background: BackgroundModel, config: DetectorConfig) -> list[BarDetection]:
    """Candidate detections of the bar in one scan (its samples in the order taken), nearest first."""
    angles, ranges, times = scan.angles_rad, scan.ranges_m, scan.sample_times_s
    if len(scan) == 0:
        return []
    index = np.nonzero(foreground_mask(angles, ranges, background, config))[0]
    if index.size == 0:
        return []
    order = index  # in the order the samples were taken
    # The sweep's net turn up to each sample: two samples a half turn or more of sweep apart are
    # different passes, never one cluster, however near in space (a bar at the seam, a revolution apart).
    turn = np.concatenate(([0.0], np.cumsum(np.remainder(np.diff(angles) + math.pi, 2 * math.pi) - math.pi)))
    clusters = _clusters(angles[order], ranges[order], turn[order], config)
    out = []
    for members in (part for c in clusters for part in _bar_parts(c, angles[order], ranges[order], config)):
        k = order[members]
        a, r = angles[k], ranges[k]
        bearing = math.atan2(float(np.sin(a).mean()), float(np.cos(a).mean()))
        out.append(BarDetection(scan.lidar_id, bearing, float(np.median(r)) + config.bar_radius_m,
                                math.fsum(times[k].tolist()) / k.size, int(k.size),
                                newest_sample_s=float(times[k].max())))  # fmt: skip
    return sorted(out, key=lambda d: d.range_m)


def foreground_mask(
    angles: np.ndarray, ranges: np.ndarray, background: BackgroundModel, config: DetectorConfig
) -> np.ndarray:
    """Samples nearer than every background bin within the bearing noise (and a bin) by the margin."""
    behind = background.nearest_within(angles, config.bearing_noise_rad + 2 * math.pi / background.bins)
    return (ranges < behind - config.margin_m) & (ranges >= config.min_range_m)


def _reach(config: DetectorConfig, range_m: float) -> float:
    """How far apart (metres) two samples of the same bar can appear at ``range_m``: the
    bar's diameter, the range noise of both, their bearing noise, one sample spacing."""
    spacing = math.radians(1.5)
    return 2 * config.bar_radius_m + 2 * config.range_noise_m + range_m * (2 * config.bearing_noise_rad + spacing)


def _clusters(angles: np.ndarray, ranges: np.ndarray, turn: np.ndarray, config: DetectorConfig) -> list[np.ndarray]:
    """Runs of samples (in the order taken; ``turn``: the sweep's net turn up to each) each within
    reach of the one before and less than half a turn of sweep after it."""
    xs, ys = ranges * np.cos(angles), ranges * np.sin(angles)
    gaps = np.hypot(np.diff(xs), np.diff(ys))
    reach = np.array([_reach(config, r) for r in np.minimum(ranges[:-1], ranges[1:])])
    apart = (gaps > reach) | (np.abs(np.diff(turn)) >= math.pi)
    return np.split(np.arange(len(angles)), np.nonzero(apart)[0] + 1)


def _bar_parts(members: np.ndarray, angles: np.ndarray, ranges: np.ndarray, config: DetectorConfig) -> list[np.ndarray]:
    """The bar-sized parts of a cluster. A cluster too large to be the bar is split at its
    widest gap if that gap stands out (three times the median gap): a bar standing next to a
    leg is two objects; a wall or a bin, sampled evenly, is one and is dropped."""
    if _bar_sized(angles[members], ranges[members], config):
        return [members]
    if len(members) == 2:
        return [members[:1], members[1:]]
    xs, ys = ranges[members] * np.cos(angles[members]), ranges[members] * np.sin(angles[members])
    gaps = np.hypot(np.diff(xs), np.diff(ys))
    widest = int(np.argmax(gaps))
    if gaps[widest] < 3 * float(np.median(gaps)):
        return []
    return _bar_parts(members[: widest + 1], angles, ranges, config) + _bar_parts(
        members[widest + 1 :], angles, ranges, config
    )


def _bar_sized(angles: np.ndarray, ranges: np.ndarray, config: DetectorConfig) -> bool:
    """Whether a cluster is no larger than the bar can look under the noise bounds."""
    xs, ys = ranges * np.cos(angles), ranges * np.sin(angles)
    extent = float(np.hypot(xs[:, None] - xs[None, :], ys[:, None] - ys[None, :]).max())
    return extent <= _reach(config, float(ranges.max()))

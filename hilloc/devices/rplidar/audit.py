"""Did the reader deliver only what the emulator sent? (for tests and benchmarks)

Compares decoded scans with the emulator's logs, in the device's own units: a standard
sample is (angle q6, distance q2) as sent; an express sample is (angle q14, distance q2)
as Slamtec's decoding of two capsules sent back to back gives it. A sample that matches
nothing sent was invented by the reader; a standard sample that matches only samples
sent more than ``window_s`` from its time stamp is counted as mistimed.
"""

from __future__ import annotations

import contextlib
import itertools
import math
import queue
import time
from collections import defaultdict
from dataclasses import dataclass

import numpy as np

from hilloc.devices.rplidar import protocol as p
from hilloc.devices.rplidar.emulator import RPLidarEmulator
from hilloc.devices.rplidar.reader import ReaderHealth, RPLidarReader
from hilloc.simulation import lab
from hilloc.simulation.scene import Scene


@dataclass(frozen=True)
class Audit:
    delivered: int  # samples in the scans
    never_sent: int  # of those, samples that match nothing sent
    sent: int  # samples with a return that the emulator sent while the scans were taken
    mistimed: int = 0  # samples that match a sent one only far from their time stamp

    @property
    def fraction_delivered(self) -> float:
        return (self.delivered - self.never_sent) / self.sent if self.sent else math.nan


def _device_angle_deg(angles_rad: np.ndarray) -> np.ndarray:
    return np.mod(-np.degrees(angles_rad), 360.0)


def audit_standard(truth_log, scans, window_s: float = 0.5) -> Audit:
    """``truth_log``: the emulator's (time, direction, range, q6, q2) rows."""
    sent_at = defaultdict(list)
    for t, _, _, q6, q2 in truth_log:
        sent_at[(q6, q2)].append(t)
    delivered = never_sent = mistimed = 0
    for scan in scans:
        q6 = np.round(_device_angle_deg(scan.angles_rad) * 64).astype(int) % p.FULL_TURN_Q6
        q2 = np.round(scan.ranges_m * 4000).astype(int)
        for a, d, t in zip(q6, q2, scan.sample_times_s, strict=True):
            delivered += 1
            times = sent_at.get((int(a), int(d)), ())
            if not times:
                never_sent += 1
            elif not any(abs(t - ts) <= window_s for ts in times):
                mistimed += 1
    return Audit(delivered, never_sent, _sent_during(truth_log, scans), mistimed)


def audit_express(capsule_log, truth_log, scans) -> Audit:
    """``capsule_log``: the capsules sent, in order, ``None`` where a scan was (re)started."""
    expected: set[tuple[int, int]] = set()
    for a, b in itertools.pairwise(capsule_log):
        if a is not None and b is not None:
            for n in p.capsule_pair_nodes(a, b):
                expected.add((n.angle_z_q14, n.distance_q2))
    delivered = never_sent = 0
    for scan in scans:
        q14 = np.round(_device_angle_deg(scan.angles_rad) * 16384 / 90).astype(int) % 65536
        q2 = np.round(scan.ranges_m * 4000).astype(int)
        for a, d in zip(q14, q2, strict=True):
            delivered += 1
            never_sent += (int(a), int(d)) not in expected
    return Audit(delivered, never_sent, _sent_during(truth_log, scans))


def _sent_during(truth_log, scans) -> int:
    if not scans:
        return 0
    t0, t1 = scans[0].t_start_s, scans[-1].t_end_s
    return sum(1 for t, _, _, _, q2 in truth_log if t0 <= t <= t1 and q2 & 0xFFFC)


@dataclass(frozen=True)
class LineNoiseRun:
    audit: Audit
    health: ReaderHealth
    scans: int
    garbage_runs: int
    garbage_bytes: int


def measure_line_noise(mode: str, seconds: float, rate_hz: float, max_run: int = 40, seed: int = 0) -> LineNoiseRun:
    """The emulated lab lidar streams for ``seconds`` with ``rate_hz`` random runs of 1..max_run
    bytes inserted; the reader decodes it over a socket; the scans are audited."""
    emulator = RPLidarEmulator(Scene(), lab.LIDAR_POSES[0], bytes(range(16)), bearing_bound_rad=math.radians(1.0),
                               range_bound_m=0.02, seed=seed)  # fmt: skip
    emulator.start()
    reader = RPLidarReader("lidar1", emulator.url, scan_mode=mode, queue_size=4096).start()
    scans = []
    try:
        deadline = time.monotonic() + 10
        while not scans and time.monotonic() < deadline:
            with contextlib.suppress(queue.Empty):
                scans.append(reader.frames.get(timeout=0.2))
        emulator.line_noise(rate_hz, max_run)
        time.sleep(seconds)
        emulator.line_noise(0.0)
    finally:
        reader.stop()
        emulator.close()
    while not reader.frames.empty():
        scans.append(reader.frames.get_nowait())
    scans = scans[1:]  # the first scan ended before the noise began
    if mode == "standard":
        audit = audit_standard(emulator.truth_log, scans)
    else:
        audit = audit_express(emulator.capsule_log, emulator.truth_log, scans)
    return LineNoiseRun(audit, reader.health(), len(scans), len(emulator.garbage_log), sum(emulator.garbage_log))

"""Review 10: the pass looked for every PASS_CHECK_SAMPLES samples of a streamed chunk
(``LabPipeline.stream`` / ``SweepDetector.feed_blocks``). What held is kept as a test: a break
in the sweep right after a fold inside a chunk, chunks of 16, 17 and 32 samples, and clock
bounds differing from one chunk to the next."""

import copy
import math
from dataclasses import replace

import numpy as np
import pytest
from test_streaming import PERIOD, cluttered, sectors

from hilloc.live.pipeline import LabPipeline
from hilloc.perception.bar_detector import DetectorConfig
from hilloc.perception.sweep import MAX_GAP_S
from hilloc.simulation import lab
from hilloc.simulation.scans import simulate_scan

from exact_oracle import contains

E_A, E_R = math.radians(1.0), 0.02


def _without(scan, t0, t1):
    """The scan less its samples in [t0, t1) (an unplug)."""
    keep = (scan.sample_times_s < t0) | (scan.sample_times_s >= t1)
    times = scan.sample_times_s[keep]
    ends = (float(times[0]), float(times[-1])) if len(times) else (scan.t_start_s, scan.t_end_s)
    return replace(scan, angles_rad=scan.angles_rad[keep], ranges_m=scan.ranges_m[keep], quality=scan.quality[keep],
                   sample_times_s=times, t_start_s=ends[0], t_end_s=ends[1])  # fmt: skip


@pytest.mark.parametrize("seed", [0, 1])
def test_a_break_right_after_a_fold_inside_a_chunk_keeps_the_truth_inside(lab_files, seed, monkeypatch):
    """Each time a chunk is folded before its last sample, the chunk is streamed again (from a copy
    of the pipeline before it) with the lidar's samples from 0..19 samples after the fold's sample
    on left out for 50-60 ms: a break inside the same chunk, often in the very next block. Chunks of
    16, 17 and 32 samples, each with its own clock bound (0, 2 or 30 ms). Every fold reported ok
    holds the bar (exact), and the breaks are counted."""
    hardware, calibration = lab_files
    scene = cluttered()
    detector = DetectorConfig(bar_radius_m=scene.bar_radius_m, bearing_noise_rad=E_A, range_noise_m=E_R)
    rng = np.random.default_rng(seed)
    parts = []
    for k in range(40):
        for i in range(3):
            scan, _ = simulate_scan(scene, f"lidar{i + 1}", lab.LIDAR_POSES[i], k * PERIOD + 0.061 * i, rng, E_A, E_R)
            for part in sectors(scan, (16, 17, 32)):
                parts.append(replace(part, time_bound_s=float(rng.choice([0.0, 0.002, 0.03]))) if k >= 10 else part)
    parts.sort(key=lambda s: s.t_end_s)
    folded_at: list[float] = []
    fold_pass = LabPipeline._fold_pass

    def recorded(self, lidar_id, sweep):
        folded_at.append(sweep.detector.time_s)
        return fold_pass(self, lidar_id, sweep)

    monkeypatch.setattr(LabPipeline, "_fold_pass", recorded)
    pipeline = LabPipeline(hardware, calibration, detector)
    folds = targeted = 0
    for n in range(len(parts)):
        part = parts[n]
        if not len(part):
            continue
        before = copy.deepcopy(pipeline)
        folded_at.clear()
        result = pipeline.stream(part)
        after = int(np.searchsorted(part.sample_times_s, folded_at[0], side="right")) if folded_at else len(part)
        first = after + int(rng.integers(0, 20))
        if result is not None and first < len(part):
            start = float(part.sample_times_s[first])
            stop = start + float(rng.uniform(MAX_GAP_S, MAX_GAP_S + 0.01))
            parts[n:] = [_without(p, start, stop) if p.lidar_id == part.lidar_id else p for p in parts[n:]]
            pipeline, targeted = before, targeted + 1
            result = pipeline.stream(parts[n])
        if result is None:
            continue
        folds += 1
        assert result.status.ok, result.status
        assert contains(result.state.markers[0], scene.bar_centre(result.time_s)), (n, result.time_s)
    assert targeted > 8 and pipeline.sweep_breaks >= targeted and folds > 60, (targeted, pipeline.sweep_breaks, folds)

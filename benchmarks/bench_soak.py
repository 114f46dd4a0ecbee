"""Memory of a long `hilloc live --sim` run (run by hand; it costs about a third of a core).

    python benchmarks/bench_soak.py --minutes 30 [--tracemalloc]

Runs the live service against the emulated lab in this process (as `hilloc live --sim`
does, no viewer, .rrd and raw log written to a temporary folder), prints the resident set
size (RSS) every minute and, at the end, the growth per hour after the first minute (the
slope of a least-squares line through the samples taken while running, from minute 1 on),
the peak, and the trend of each .rrd part's peak. The
.rrd is split into 5-minute parts (``RRD_PART_S``), so RSS is a saw-tooth of that period:
a 30-minute run spans six teeth. Target: < 20 MB/h. ``--tracemalloc`` also prints the ten source lines whose allocations
grew most between minute 1 and the end (slower; for finding a leak, not for the figure).
"""

from __future__ import annotations

import argparse
import math
import os
import tempfile
import threading
import time
import tracemalloc
from pathlib import Path

import numpy as np

from hilloc.config import default_path, load_calibration, load_hardware
from hilloc.live.rerun_sink import RRD_PART_S
from hilloc.live.service import run_live

TARGET_MB_PER_H = 20.0


def rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--every-s", type=float, default=60.0, help="RSS sample period (default: 60 s)")
    parser.add_argument("--tracemalloc", action="store_true")
    args = parser.parse_args()
    hardware_path, calibration_path = default_path("hardware/lab.toml"), default_path("calibration/lab.toml")
    hardware = load_hardware(hardware_path)
    calibration = load_calibration(calibration_path, hardware)
    samples: list[tuple[float, float]] = []
    done = threading.Event()
    snapshots = {}
    start = time.monotonic()

    def sample() -> None:
        k = 0
        while not done.wait(max(0.0, start + k * args.every_s - time.monotonic())):
            t, rss = time.monotonic() - start, rss_mb()
            samples.append((t, rss))
            print(f"{t / 60:6.1f} min  RSS {rss:7.1f} MB", flush=True)
            if args.tracemalloc and k == 1:
                snapshots["first"] = tracemalloc.take_snapshot()
            k += 1

    if args.tracemalloc:
        tracemalloc.start(8)
    sampler = threading.Thread(target=sample, daemon=True)
    sampler.start()
    with tempfile.TemporaryDirectory() as out:
        summary = run_live(hardware, calibration, hardware_path.read_text(), calibration_path.read_text(),
                           Path(out), 60 * args.minutes, session="soak", sim=True)  # fmt: skip
        done.set()
        sampler.join()
        closed = rss_mb()  # after shutdown (files finished): not a running service's figure
        raw_mb = sum(p.stat().st_size for p in summary.log_parts) / 2**20
    t, rss = np.array(samples).T
    after = t >= min(60.0, t[-1] / 2)
    slope = np.polyfit(t[after] / 3600, rss[after], 1)[0] if after.sum() >= 2 else float("nan")
    # RSS is a saw-tooth of the .rrd part period: the trend of each part's peak is the robust figure.
    part_s = RRD_PART_S
    peaks = [(k * part_s, rss[(t >= k * part_s) & (t < (k + 1) * part_s)].max())
             for k in range(1, int(t[-1] // part_s) + 1) if ((t >= k * part_s) & (t < (k + 1) * part_s)).any()]
    peak_slope = np.polyfit([a / 3600 for a, _ in peaks], [b for _, b in peaks], 1)[0] if len(peaks) >= 2 else math.nan
    print(f"steps {summary.steps}, checked {summary.checked}, marker inside {summary.marker_contained}; "
          f"raw log {raw_mb:.0f} MB in {len(summary.log_parts)} part(s), .rrd in {len(summary.rrd_parts)} part(s)")
    verdict = "meets" if slope < TARGET_MB_PER_H else "MISSES"
    print(f"RSS {rss[0]:.1f} MB at start, {rss[after][0]:.1f} MB after the first minute, {rss[-1]:.1f} MB at the "
          f"last sample, {rss[after].max():.1f} MB at most after the first minute ({closed:.1f} MB after shutdown)")
    print(f"growth after the first minute: {slope:+.1f} MB/h (least squares, {verdict} the target "
          f"< {TARGET_MB_PER_H:.0f} MB/h); peaks of the {part_s / 60:.0f}-minute parts {peak_slope:+.1f} MB/h "
          f"({', '.join(f'{b:.0f}' for _, b in peaks)} MB)")
    if args.tracemalloc and "first" in snapshots:
        print("largest growth by source line since minute 1:")
        for stat in tracemalloc.take_snapshot().compare_to(snapshots["first"], "lineno")[:10]:
            print(f"  {stat}")


if __name__ == "__main__":
    main()

"""Latency and CPU of the whole live service against the emulated lab (run by hand).

    python benchmarks/bench_live.py [--seconds 30] [--rotation-hz 10]

Per-step latency is from a scan's completion (the arrival of its last sample) to its sets
being logged to Rerun, median and p99; CPU is the process's CPU time over wall time (1.0 =
one core). The emulators (three lidars at --rotation-hz, Motive at 120 Hz) run in the same
process and share its interpreter lock, so both figures are upper bounds of the service's
own cost. The baseline in the same process is the pipeline alone fed the same recorded
scans (``hilloc replay``), per step.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from hilloc.config import load_calibration, load_hardware
from hilloc.devices.rplidar import emulator as rplidar_emulator
from hilloc.live.service import replay, run_live


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=30.0)
    parser.add_argument("--rotation-hz", type=float, default=10.0)
    args = parser.parse_args()
    original = rplidar_emulator.RPLidarEmulator.__init__

    def faster(self, *a, **k):
        k.setdefault("rotation_hz", args.rotation_hz)
        original(self, *a, **k)

    rplidar_emulator.RPLidarEmulator.__init__ = faster
    hardware_path, calibration_path = Path("hardware/lab.toml"), Path("calibration/lab.toml")
    hardware = load_hardware(hardware_path)
    calibration = load_calibration(calibration_path, hardware)
    with tempfile.TemporaryDirectory() as out:
        cpu0, wall0 = time.process_time(), time.monotonic()
        summary = run_live(hardware, calibration, hardware_path.read_text(), calibration_path.read_text(),
                           Path(out), args.seconds, session="bench", sim=True)  # fmt: skip
        cpu = (time.process_time() - cpu0) / (time.monotonic() - wall0)
        lat = np.array(summary.latencies_s) * 1000
        t0 = time.perf_counter()
        replayed, steps, _, _ = replay(Path(out) / "bench.mcap", Path(out) / "replay.rrd")
        per_step = (time.perf_counter() - t0) / max(1, len(steps)) * 1000
    print(f"lidars at {args.rotation_hz} Hz, OptiTrack 120 Hz, {args.seconds:.0f} s: {summary.steps} steps, "
          f"contained {summary.marker_contained}/{summary.checked}")  # fmt: skip
    print(f"latency scan complete -> sets logged: median {np.median(lat):.1f} ms, p99 {np.percentile(lat, 99):.1f} ms")
    print(f"CPU of the process (service + emulators): {cpu:.2f} cores")
    print(f"baseline, replay of the same log (pipeline + Rerun file sink, no devices): {per_step:.2f} ms per step; "
          f"live median x{np.median(lat) / per_step:.1f} of it")  # fmt: skip


if __name__ == "__main__":
    main()

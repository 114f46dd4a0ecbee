"""Latency and CPU of the whole live service against the emulated lab (run by hand).

    python benchmarks/bench_live.py [--seconds 30] [--rotation-hz 10]

Per-step latency is from a scan's completion (the arrival of its last sample) to its sets
being logged to Rerun, median and p99; CPU is the process's CPU time over wall time (1.0 =
one core) of the service process. The emulators (three lidars at --rotation-hz, Motive at
120 Hz) run in a process of their own (``hilloc.simulation.emulated_lab``), as the devices
would, talking over loopback. The baseline in the same process is the pipeline alone fed the same recorded
scans (``hilloc replay``), per step.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from hilloc.config import load_calibration, load_hardware
from hilloc.live.service import SIM_BEARING_NOISE_RAD, SIM_RANGE_NOISE_M, replay, run_live
from hilloc.perception.bar_detector import DetectorConfig


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=30.0)
    parser.add_argument("--rotation-hz", type=float, default=10.0)
    args = parser.parse_args()
    hardware_path, calibration_path = Path("hardware/lab.toml"), Path("calibration/lab.toml")
    hardware = load_hardware(hardware_path)
    calibration = load_calibration(calibration_path, hardware)
    emulators = subprocess.Popen(
        [sys.executable, "-m", "hilloc.simulation.emulated_lab", "--rotation-hz", str(args.rotation_hz)],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    where = json.loads(emulators.stdout.readline())
    lidars = tuple(
        replace(h, port=where["lidars"][h.lidar_id], serial=where["serials"][h.lidar_id]) for h in hardware.lidars
    )
    natnet = replace(
        hardware.natnet, server=where["natnet"][0], command_port=where["natnet"][1], local_address="127.0.0.1"
    )
    devices = replace(hardware, lidars=lidars, natnet=natnet)
    detector = DetectorConfig(bar_radius_m=hardware.bar_radius_m, bearing_noise_rad=SIM_BEARING_NOISE_RAD,
                              range_noise_m=SIM_RANGE_NOISE_M)  # fmt: skip
    try:
        with tempfile.TemporaryDirectory() as out:
            cpu0, wall0 = time.process_time(), time.monotonic()
            summary = run_live(devices, calibration, hardware_path.read_text(), calibration_path.read_text(),
                               Path(out), args.seconds, session="bench", detector=detector)  # fmt: skip
            cpu = (time.process_time() - cpu0) / (time.monotonic() - wall0)
            lat = np.array(summary.latencies_s) * 1000
            t0 = time.perf_counter()
            _, steps, _, _ = replay(Path(out) / "bench.mcap", Path(out) / "replay.rrd")
            per_step = (time.perf_counter() - t0) / max(1, len(steps)) * 1000
    finally:
        emulators.stdin.close()
        emulators.wait(timeout=10)
    print(f"lidars at {args.rotation_hz} Hz, OptiTrack 120 Hz, {args.seconds:.0f} s: {summary.steps} steps, "
          f"contained {summary.marker_contained}/{summary.checked}, sink drops {summary.sink_drops}")  # fmt: skip
    print(f"latency scan complete -> sets logged: median {np.median(lat):.1f} ms, p99 {np.percentile(lat, 99):.1f} ms")
    print(f"CPU of the service process: {cpu:.2f} cores (emulators in their own process)")
    print(f"baseline, replay of the same log (pipeline + Rerun file sink): {per_step:.2f} ms per step; "
          f"live median x{np.median(lat) / per_step:.1f} of it")  # fmt: skip


if __name__ == "__main__":
    main()

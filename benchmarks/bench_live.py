"""Set age, latency and CPU of the whole live service against the emulated lab (run by hand).

    python benchmarks/bench_live.py [--seconds 30] [--rotation-hz 10]

Two runs, three lidars at --rotation-hz and Motive at 120 Hz each:

- *own process*: the emulators (``hilloc.simulation.emulated_lab``) started by this script
  in a process of their own, as the devices would be, talking over loopback;
- *README command*: ``run_live(sim=True)``, what ``hilloc live --sim`` runs (which now starts
  the emulated lab in a child process of the service itself).

Per run: the *set age* (the issue 14 figure: from the newest sample of the newest detection
folded in to the sets handed to the sinks), median and p99; next to it the earlier figure
"scan complete -> sets logged" (now: the sector that completed the fold's pass -> logged to
Rerun); the step time (the pipeline's call that made a step); CPU of this process over wall
time (1.0 = one core). Baseline in the same process: the pipeline alone replaying the first
run's raw log (``hilloc replay``), per step; the live step median is printed as a ratio of it.

Also, on simulated scans and their own clock (no wall time, no machine load): the set age in
sample time, from the newest sample of the newest detection folded in to the last sample of
the input that made the step, of the scan-wise fold (``LabPipeline.process``: a whole
revolution at a time) against the sector-wise one (``LabPipeline.stream``: sectors of 10
samples, ~5 ms, as the reader streams them), both on the same scans in the same process,
after the first 10 steps of each (while the set is the whole field, a pass is a revolution).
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
from hilloc.live.pipeline import LabPipeline
from hilloc.live.service import SIM_BEARING_NOISE_RAD, SIM_RANGE_NOISE_M, Summary, replay, run_live
from hilloc.perception.bar_detector import DetectorConfig
from hilloc.simulation import lab
from hilloc.simulation.scans import simulate_scan
from hilloc.simulation.scene import Scene

HARDWARE, CALIBRATION = Path("hardware/lab.toml"), Path("calibration/lab.toml")


def own_process_run(seconds: float, rotation_hz: float, out: Path) -> tuple[Summary, float]:
    hardware = load_hardware(HARDWARE)
    calibration = load_calibration(CALIBRATION, hardware)
    emulators = subprocess.Popen(
        [sys.executable, "-m", "hilloc.simulation.emulated_lab", "--rotation-hz", str(rotation_hz)],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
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
        cpu0, wall0 = time.process_time(), time.monotonic()
        summary = run_live(devices, calibration, HARDWARE.read_text(), CALIBRATION.read_text(), out, seconds,
                           session="own", detector=detector)  # fmt: skip
        return summary, (time.process_time() - cpu0) / (time.monotonic() - wall0)
    finally:
        emulators.stdin.close()
        emulators.wait(timeout=10)


def readme_run(seconds: float, rotation_hz: float, out: Path) -> tuple[Summary, float]:
    hardware = load_hardware(HARDWARE)
    calibration = load_calibration(CALIBRATION, hardware)
    cpu0, wall0 = time.process_time(), time.monotonic()
    summary = run_live(hardware, calibration, HARDWARE.read_text(), CALIBRATION.read_text(), out, seconds,
                       session="readme", sim=True, sim_rotation_hz=rotation_hz)  # fmt: skip
    return summary, (time.process_time() - cpu0) / (time.monotonic() - wall0)


def sample_clock_ages(rotation_hz: float, revolutions: int = 60) -> dict[str, list[float]]:
    """Set ages in sample time of the scan-wise and the sector-wise fold of the same scans."""
    hardware = load_hardware(HARDWARE)
    calibration = load_calibration(CALIBRATION, hardware)
    detector = DetectorConfig(bar_radius_m=hardware.bar_radius_m, bearing_noise_rad=SIM_BEARING_NOISE_RAD,
                              range_noise_m=SIM_RANGE_NOISE_M)  # fmt: skip
    scene = Scene(bar_radius_m=hardware.bar_radius_m, robot_radius_m=hardware.robot_radius_m)
    rng = np.random.default_rng(0)
    period = 1 / rotation_hz
    scans = sorted((simulate_scan(scene, f"lidar{i + 1}", lab.LIDAR_POSES[i], k * period + i * period / 3, rng,
                                  SIM_BEARING_NOISE_RAD, SIM_RANGE_NOISE_M, rotation_hz)[0]
                    for k in range(revolutions) for i in range(3)), key=lambda s: s.t_end_s)  # fmt: skip
    ages: dict[str, list[float]] = {"scan-wise": [], "sector-wise": []}
    scan_wise, sector_wise = LabPipeline(hardware, calibration, detector), LabPipeline(hardware, calibration, detector)
    sectors = []
    for scan in scans:
        result = scan_wise.process(scan)
        if result is not None:
            ages["scan-wise"].append(scan.t_end_s - result.newest_sample_s)
        for start in range(0, len(scan), 10):
            end = min(len(scan), start + 10)
            sectors.append(replace(scan, angles_rad=scan.angles_rad[start:end], ranges_m=scan.ranges_m[start:end],
                                   quality=scan.quality[start:end], sample_times_s=scan.sample_times_s[start:end],
                                   t_start_s=float(scan.sample_times_s[start]),
                                   t_end_s=float(scan.sample_times_s[end - 1]),
                                   ends_revolution=end == len(scan)))  # fmt: skip
    for sector in sorted(sectors, key=lambda s: s.t_end_s):
        result = sector_wise.stream(sector)
        if result is not None:
            ages["sector-wise"].append(sector.t_end_s - result.newest_sample_s)
    return {name: values[10:] for name, values in ages.items()}  # after the sets have left the whole field


def ms(values: list[float]) -> str:
    v = np.array(values) * 1000
    return f"median {np.median(v):6.1f} ms, p99 {np.percentile(v, 99):6.1f} ms" if v.size else "none"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=30.0)
    parser.add_argument("--rotation-hz", type=float, default=10.0)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        runs = {"own process": own_process_run(args.seconds, args.rotation_hz, out),
                "README command": readme_run(args.seconds, args.rotation_hz, out)}  # fmt: skip
        t0 = time.perf_counter()
        _, steps, _, _ = replay(out / "own.mcap", out / "replay.rrd")
        per_step = (time.perf_counter() - t0) / max(1, len(steps))
    print(f"3 lidars at {args.rotation_hz} Hz, OptiTrack 120 Hz, {args.seconds:.0f} s per run")
    for name, (summary, cpu) in runs.items():
        print(f"emulators in {name}: {summary.steps} steps, contained {summary.marker_contained}/{summary.checked}, "
              f"sink drops {summary.sink_drops}, CPU of the service process {cpu:.2f} cores")  # fmt: skip
        print(f"  set age (newest sample folded in -> sets to the sinks): {ms(summary.set_ages_s)}")
        print(f"  sector complete -> sets logged (was: scan complete):    {ms(summary.latencies_s)}")
        print(f"  step (pipeline call that made a step):                  {ms(summary.step_times_s)}; "
              f"x{np.median(summary.step_times_s) / per_step:.2f} of the baseline")  # fmt: skip
    print(f"baseline, replay of the first run's log (pipeline + Rerun file sink): {per_step * 1000:.2f} ms per step")
    ages = sample_clock_ages(args.rotation_hz)
    print(f"set age in sample time (simulated scans, {args.rotation_hz} Hz, no wall clock):")
    for name, values in ages.items():
        print(f"  {name:<12} {ms(values)} ({len(values)} steps)")
    ratio = np.percentile(ages["sector-wise"], 99) / np.percentile(ages["scan-wise"], 99)
    print(f"  p99 ratio sector-wise / scan-wise: x{ratio:.2f}")


if __name__ == "__main__":
    main()

"""The emulated lab read directly vs through Zenoh nodes (run by hand).

    python benchmarks/bench_transport.py [--seconds 20] [--repeats 2]

Each run is ``hilloc live --sim`` for ``--seconds``: once with the readers in the service
(``--transport usb``: socket:// and UDP to the in-process emulators), once with three lidar
nodes and a mocap node as processes of their own publishing over ``tcp/127.0.0.1``
(``--transport zenoh``), alternating. Per step: latency from the scan's last sample (on the
service's clock, for Zenoh the node's stamp moved by the measured offset) to its sets being
logged, median and p99, and the ratio zenoh / direct in the same process; containment of
every checked step; the clock bound of each node at the end.
"""

from __future__ import annotations

import argparse
import io
import re
import tempfile
from pathlib import Path

import numpy as np

from hilloc.config import load_calibration, load_hardware
from hilloc.live.service import run_live


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--repeats", type=int, default=2)
    args = parser.parse_args()
    hardware_path, calibration_path = Path("hardware/lab.toml"), Path("calibration/lab.toml")
    hardware = load_hardware(hardware_path)
    calibration = load_calibration(calibration_path, hardware)
    latencies: dict[str, list[float]] = {"usb": [], "zenoh": []}
    bounds: list[float] = []
    with tempfile.TemporaryDirectory() as out:
        for k in range(args.repeats):
            for transport in ("usb", "zenoh"):
                text = io.StringIO()
                s = run_live(hardware, calibration, hardware_path.read_text(), calibration_path.read_text(),
                             Path(out), args.seconds, session=f"{transport}{k}", sim=True, transport=transport,
                             out=text)  # fmt: skip
                latencies[transport] += s.latencies_s
                bounds += [float(b) for b in re.findall(r"clock bound ([0-9.]+) ms", text.getvalue())]
                print(f"{transport:5s} run {k}: steps {s.steps}, checked {s.checked}, marker inside "
                      f"{s.marker_contained}, body inside {s.body_contained}, empty {s.empty_sets}")  # fmt: skip
    print("| transport | steps timed | latency median | p99 |")
    print("| --- | --- | --- | --- |")
    for transport, values in latencies.items():
        lat = np.array(values) * 1000
        print(f"| {transport} | {len(lat)} | {np.median(lat):.1f} ms | {np.percentile(lat, 99):.1f} ms |")
    usb, zen = (np.array(latencies[t]) for t in ("usb", "zenoh"))
    print(f"ratio zenoh / direct: median {np.median(zen) / np.median(usb):.2f}, "
          f"p99 {np.percentile(zen, 99) / np.percentile(usb, 99):.2f}")  # fmt: skip
    if bounds:
        print(f"clock bounds at the end of the runs: {min(bounds):.3f}-{max(bounds):.3f} ms")


if __name__ == "__main__":
    main()

"""The emulated lab as a process of its own: ``python -m hilloc.simulation.emulated_lab``.

Starts the emulators ``hilloc live --sim`` uses (three RPLidar A1M8 on socket:// URLs,
Motive on UDP) and prints one JSON line: {"lidars": {id: url}, "serials": {id: hex},
"natnet": [host, port]}. It runs until its standard input closes (or ``--seconds``), so the
service (``hilloc live --sim``) and the benchmarks run without the emulators sharing their
interpreter. A line ``unplug LIDAR SECONDS`` on its standard input unplugs that lidar.
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
import time

from hilloc.config import load_calibration, load_hardware


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--hardware", default="hardware/lab.toml")
    parser.add_argument("--calibration", default="calibration/lab.toml")
    parser.add_argument("--rotation-hz", type=float, default=5.5)
    parser.add_argument("--seconds", type=float, default=None)
    args = parser.parse_args(argv)
    from hilloc.live.service import start_emulators

    hardware = load_hardware(args.hardware)
    calibration = load_calibration(args.calibration, hardware)
    emulated, emulators = start_emulators(hardware, calibration, rotation_hz=args.rotation_hz)
    print(json.dumps({
        "lidars": {h.lidar_id: h.port for h in emulated.lidars},
        "serials": {h.lidar_id: h.serial for h in emulated.lidars},
        "natnet": [emulated.natnet.server, emulated.natnet.command_port],
    }), flush=True)  # fmt: skip
    closed = threading.Event()
    lidars = {h.lidar_id: e for h, e in zip(hardware.lidars, emulators, strict=False)}

    def commands() -> None:
        for line in sys.stdin:
            words = line.split()
            if len(words) == 3 and words[0] == "unplug" and words[1] in lidars:
                lidars[words[1]].unplug(float(words[2]))
        closed.set()

    threading.Thread(target=commands, daemon=True).start()
    closed.wait(args.seconds)
    for emulator in emulators:
        emulator.close()
    time.sleep(0.1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

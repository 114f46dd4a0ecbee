"""Does Slamtec's own SDK (2.x ``ultra_simple``) run against the emulator? (run by hand)

Build the SDK outside the repository (never commit it), then point this at the binary:

    # a copy of Slamtec's public SDK (GitHub Slamtec/rplidar_sdk, 2.1.0 tested) in /tmp/rplidar_sdk
    make -C /tmp/rplidar_sdk/sdk && make -C /tmp/rplidar_sdk/app/ultra_simple
    python benchmarks/check_ultra_simple.py /tmp/rplidar_sdk/output/Linux/Release/ultra_simple

The emulator serves a pty (``pty=True``); ultra_simple opens it as a serial port, reads
info and health, asks GET_LIDAR_CONF for the typical scan mode and its details, starts
it (an A1 on firmware 1.29: Sensitivity, ultra capsules) and prints every revolution.
This prints the requests it sent, the revolutions it printed and how many printed
samples with a return are not among those the emulator sent (must be 0; the SDK's
``ascendScanData`` gives samples without a return interpolated angles of its own).
"""

from __future__ import annotations

import argparse
import itertools
import re
import signal
import subprocess
import tempfile
import time

from hilloc.devices.rplidar import protocol as p
from hilloc.devices.rplidar.emulator import RPLidarEmulator
from hilloc.simulation import lab
from hilloc.simulation.scene import Scene


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("ultra_simple", help="path of the built ultra_simple binary")
    parser.add_argument("--seconds", type=float, default=5.0)
    args = parser.parse_args()
    emulator = RPLidarEmulator(Scene(), lab.LIDAR_POSES[0], bytes.fromhex("8A2C9A84C0E29BD1A5E09DF0D4664A15"), pty=True)
    port = emulator.start()
    with tempfile.TemporaryFile("w+") as log:  # a file, not a pipe: a full pipe would stall it
        client = subprocess.Popen([args.ultra_simple, "--channel", "--serial", port, "115200"], stdout=log,
                                  stderr=subprocess.STDOUT, text=True)  # fmt: skip
        time.sleep(args.seconds)
        client.send_signal(signal.SIGINT)
        try:
            client.wait(timeout=10)
        except subprocess.TimeoutExpired:
            client.kill()
            client.wait()
        emulator.close()
        log.seek(0)
        out = log.read()
    lines = out.splitlines()
    print("\n".join(lines[:8]), "\n...")
    t0 = emulator.requests[0][0] if emulator.requests else 0.0
    print("requests received:")
    for t, request in emulator.requests:
        print(f"  {t - t0:6.3f} s  {request.command:02X} {request.payload.hex(' ')}")
    sent = set()
    for a, b in itertools.pairwise(emulator.capsule_log):
        if a is not None and b is not None:
            for n in p.capsule_pair_nodes(a, b):
                sent.add((f"{n.angle_z_q14 * 90.0 / 16384.0:03.2f}", f"{n.distance_q2 / 4.0:08.2f}"))
    printed = re.findall(r"theta: (\S+) Dist: (\S+) Q", out)
    returns = [s for s in printed if float(s[1]) > 0]  # no-return angles are re-interpolated by ascendScanData
    revolutions = sum(1 for line in lines if line.startswith("S "))
    strays = sum(s not in sent for s in returns)
    print(f"exit code {client.returncode}; revolutions printed {revolutions}; samples printed {len(printed)}, "
          f"{len(returns)} with a return, of those not among the samples sent {strays}")  # fmt: skip


if __name__ == "__main__":
    main()

"""Line noise against the RPLidar reader: is any sample invented, and how many real ones arrive?

    python benchmarks/bench_rplidar_garbage.py                    # 20 s standard + 20 s express
    python benchmarks/bench_rplidar_garbage.py --seconds 5 --rate 20 --decoder-events 100000

The emulated A1 streams a scan of the lab while random runs of 1..--max-run bytes are
inserted into the stream at random places, --rate runs a second; the real reader
decodes it over a socket. Every delivered sample is looked up among those sent
(``hilloc.devices.rplidar.audit``): "never sent" must be 0. "delivered" is the fraction of
the samples with a return, sent while the scans were taken, that came out; "mistimed"
counts standard samples stamped more than 0.5 s from when they were sent (a loaded
machine that starves the emulator's or the reader's thread).

--decoder-events also feeds the standard-scan decoder alone with that many garbage runs
in emulated nodes (no sockets, no clock), to estimate the rare rate at which a garbage
run still yields a sample no resync can tell from a real one.
"""

from __future__ import annotations

import argparse

import numpy as np

from hilloc.devices.rplidar import protocol as p
from hilloc.devices.rplidar.audit import measure_line_noise
from hilloc.devices.rplidar.emulator import RPLidarEmulator
from hilloc.devices.rplidar.stream import StandardScanStream
from hilloc.simulation import lab
from hilloc.simulation.scene import Scene

SERIAL = bytes(range(16))


def decoder_sweep(events: int, max_run: int, seed: int) -> tuple[int, int, int]:
    """(samples delivered, delivered never sent, nodes sent) for the standard decoder alone."""
    rng = np.random.default_rng(seed)
    emulator = RPLidarEmulator(Scene(), lab.LIDAR_POSES[0], SERIAL, bearing_bound_rad=np.radians(1.0),
                               range_bound_m=0.02, seed=seed)  # fmt: skip
    count = events * 50  # one garbage run per 50 nodes on average
    frames = []
    for k in range(count):
        t = k * 500e-6
        direction, true_range = emulator._sample(t)
        start = k > 0 and emulator._revolution(t) != emulator._revolution(t - 500e-6)
        frames.append(emulator._node(t, start, direction, true_range).encode())
    sent = set(frames)
    stream = bytearray(b"".join(frames))
    for at in np.sort(rng.integers(0, len(stream), events))[::-1]:
        stream[at:at] = rng.integers(0, 256, int(rng.integers(1, max_run + 1)), dtype=np.uint8).tobytes()
    decoder = StandardScanStream()
    delivered = invented = 0
    data, k = bytes(stream), 0
    while k < len(data):
        n = int(rng.integers(1, 600))
        for s in decoder.feed(data[k : k + n]):
            delivered += 1
            frame = p.ScanNode(s.start, s.quality, round(s.angle_deg * 64), round(s.distance_mm * 4)).encode()
            invented += frame not in sent
        k += n
    return delivered, invented, count


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=20.0, help="noise per scan mode (default 20)")
    parser.add_argument("--rate", type=float, default=5.0, help="garbage runs per second (default 5)")
    parser.add_argument("--max-run", type=int, default=40, help="longest garbage run in bytes (default 40)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--decoder-events", type=int, default=0, help="also sweep the decoder alone")
    args = parser.parse_args()
    print(f"line noise: {args.rate:g} runs/s of 1..{args.max_run} random bytes, {args.seconds:g} s per mode")
    print(f"{'mode':9} {'runs':>5} {'bytes':>6} {'scans':>5} {'sent':>7} {'delivered':>9} {'never sent':>10} "
          f"{'mistimed':>8} {'resyncs':>7} {'dropped B':>9}")  # fmt: skip
    for mode in ("standard", "express"):
        run = measure_line_noise(mode, args.seconds, args.rate, args.max_run, args.seed)
        a, h = run.audit, run.health
        print(f"{mode:9} {run.garbage_runs:5d} {run.garbage_bytes:6d} {run.scans:5d} {a.sent:7d} "
              f"{a.fraction_delivered:9.2%} {a.never_sent:10d} {a.mistimed:8d} {h.resyncs:7d} "
              f"{h.bytes_dropped:9d}")  # fmt: skip
    if args.decoder_events:
        delivered, invented, count = decoder_sweep(args.decoder_events, args.max_run, args.seed)
        print(f"decoder alone: {args.decoder_events} garbage runs in {count} nodes: delivered {delivered / count:.2%}"
              f", never sent {invented} ({invented / args.decoder_events:.2e} per garbage run)")  # fmt: skip


if __name__ == "__main__":
    main()

"""Line noise against the RPLidar reader: is any sample invented, and how many real ones arrive?

    python benchmarks/bench_rplidar_garbage.py                    # 20 s standard + 20 s express
    python benchmarks/bench_rplidar_garbage.py --seconds 5 --rate 20

The emulated A1 streams a scan of the lab while random runs of 1..--max-run bytes are
inserted into the stream at random places, --rate runs a second; the real reader
decodes it over a socket. Every delivered sample is looked up among those sent
(``hilloc.devices.rplidar.audit``): "never sent" must be 0. "delivered" is the fraction of
the samples with a return, sent while the scans were taken, that came out; "mistimed"
counts standard samples stamped more than 0.5 s from when they were sent (a loaded
machine that starves the emulator's or the reader's thread).

--decoder-events N also feeds the standard-scan decoder alone (no sockets, no clock) N garbage
runs of each --kinds, for each --seeds, one every ~20 emulated nodes at a random byte of a node:
random bytes of 1..40, 5 or 10 B, or bytes of the ~24 nodes just sent, not aligned with a node
(``shifted``: the adversarial case, a replay that continues the angle sequence). It reports
samples never sent, sent samples delivered away from their place (replayed copies), and the
fraction of the intact nodes delivered 3, 2, 1 before and 1, 2, 3 after each run. What the decoder
guarantees, and why it cannot be 0 for every stream, is in ``hilloc/devices/rplidar/stream.py``.

    python benchmarks/bench_rplidar_garbage.py --seconds 0 --decoder-events 100000 --seeds 0,1,2
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass

import numpy as np

from hilloc.devices.rplidar import protocol as p
from hilloc.devices.rplidar.audit import measure_line_noise
from hilloc.devices.rplidar.emulator import RPLidarEmulator
from hilloc.devices.rplidar.stream import StandardScanStream
from hilloc.simulation import lab
from hilloc.simulation.scene import Scene

#: Garbage run kinds for the decoder sweep: (content, shortest, longest length in bytes).
GARBAGE_KINDS = {
    "random": ("random", 1, 40),
    "random5": ("random", 5, 5),
    "random10": ("random", 10, 10),
    "shifted": ("shifted", 1, 40),
    "shifted5": ("shifted", 5, 5),
    "shifted10": ("shifted", 10, 10),
}
NODES_BETWEEN_RUNS = 20


@dataclass(frozen=True)
class DecoderSweep:
    runs: int
    sent: int  # intact sent nodes
    delivered: int  # of those, delivered at their own place
    never_sent: int  # delivered samples matching no sent node
    misplaced: int  # delivered samples matching a sent node, but not at its place (replayed copies)
    before: tuple[float, ...]  # fraction delivered of the intact node 3, 2, 1 before each run
    after: tuple[float, ...]  # ... 1, 2, 3 after each run


def sent_nodes(count: int, seed: int) -> list[bytes]:
    """``count`` consecutive standard nodes of the lab lidar (2 k samples/s, 1 deg bearing noise)."""
    emulator = RPLidarEmulator(Scene(), lab.LIDAR_POSES[0], bytes(range(16)), bearing_bound_rad=np.radians(1.0),
                               range_bound_m=0.02, seed=seed)  # fmt: skip
    frames = []
    for k in range(count):
        t = k * 500e-6
        direction, true_range = emulator._sample(t)
        start = k > 0 and emulator._revolution(t) != emulator._revolution(t - 500e-6)
        frames.append(emulator._node(t, start, direction, true_range).encode())
    return frames


def decoder_sweep(runs: int, kind: str, seed: int, decoder=StandardScanStream, base=None) -> DecoderSweep:
    """Feeds the standard-scan decoder alone a stream of sent nodes with ``runs`` garbage runs of
    ``kind`` inserted, one every ~``NODES_BETWEEN_RUNS`` nodes at a random byte of a random node."""
    content, shortest, longest = GARBAGE_KINDS[kind]
    rng = np.random.default_rng(seed)
    base = base if base is not None else sent_nodes(20000, seed)
    sent = set(base)
    pieces: list[bytes] = []
    own_end: dict[int, bytes] = {}  # end position in the stream -> the intact node ending there
    around: list[tuple[list[int], list[int]]] = []  # per run: the intact nodes' ends before, after
    position = 0
    index = 0  # nodes of the (repeated) base stream
    intact_ends: list[int] = []

    def emit(frame: bytes) -> None:
        nonlocal position
        pieces.append(frame)
        position += len(frame)
        own_end[position] = frame
        intact_ends.append(position)

    for _ in range(runs):
        for _ in range(int(rng.integers(NODES_BETWEEN_RUNS // 2, NODES_BETWEEN_RUNS * 3 // 2))):
            emit(base[index % len(base)])
            index += 1
        length = int(rng.integers(shortest, longest + 1))
        if content == "random":
            garbage = rng.integers(0, 256, length, dtype=np.uint8).tobytes()
        else:  # bytes of nearby sent nodes, not aligned with a node
            source = b"".join(base[(index - 24) % len(base) : (index - 24) % len(base) + 24])
            if len(source) < 120:
                source = b"".join(base[:24])
            shift = 5 * int(rng.integers(0, 16)) + int(rng.integers(1, 5))
            garbage = source[shift : shift + length]
        before = intact_ends[-3:]
        cut = int(rng.integers(0, 5))
        if cut == 0:
            pieces.append(garbage)
            position += length
        else:  # garbage inside a node: that node is no longer sent intact
            frame = base[index % len(base)]
            index += 1
            pieces.append(frame[:cut] + garbage + frame[cut:])
            position += len(frame) + length
        first_after = len(intact_ends)
        for _ in range(3):
            emit(base[index % len(base)])
            index += 1
        around.append((before, intact_ends[first_after : first_after + 3]))
    data = b"".join(pieces)
    stream = decoder()
    delivered_at: dict[int, bytes] = {}
    never_sent = misplaced = 0
    k = 0
    while k < len(data):
        n = int(rng.integers(1, 600))
        for s in stream.feed(data[k : k + n]):
            frame = p.ScanNode(s.start, s.quality, round(s.angle_deg * 64), round(s.distance_mm * 4)).encode()
            end = int(s.position)
            if own_end.get(end) == frame:
                delivered_at[end] = frame
            elif frame in sent:
                misplaced += 1
            else:
                never_sent += 1
        k += n
    before = tuple(float(np.mean([b[-3 + i] in delivered_at for b, _ in around if len(b) == 3])) for i in range(3))
    after = tuple(float(np.mean([a[i] in delivered_at for _, a in around])) for i in range(3))
    return DecoderSweep(runs, len(own_end), len(delivered_at), never_sent, misplaced, before, after)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=20.0, help="noise per scan mode (default 20)")
    parser.add_argument("--rate", type=float, default=5.0, help="garbage runs per second (default 5)")
    parser.add_argument("--max-run", type=int, default=40, help="longest garbage run in bytes (default 40)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--decoder-events", type=int, default=0, help="garbage runs to feed the decoder alone")
    parser.add_argument("--kinds", default=",".join(GARBAGE_KINDS), help="garbage kinds for --decoder-events")
    parser.add_argument("--seeds", default="0", help="seeds for --decoder-events, comma-separated")
    args = parser.parse_args()
    if args.seconds > 0:
        print(f"line noise: {args.rate:g} runs/s of 1..{args.max_run} random bytes, {args.seconds:g} s per mode")
        print(f"{'mode':9} {'runs':>5} {'bytes':>6} {'scans':>5} {'sent':>7} {'delivered':>9} {'never sent':>10} "
              f"{'mistimed':>8} {'resyncs':>7} {'dropped B':>9}")  # fmt: skip
    for mode in ("standard", "express") if args.seconds > 0 else ():
        run = measure_line_noise(mode, args.seconds, args.rate, args.max_run, args.seed)
        a, h = run.audit, run.health
        print(f"{mode:9} {run.garbage_runs:5d} {run.garbage_bytes:6d} {run.scans:5d} {a.sent:7d} "
              f"{a.fraction_delivered:9.2%} {a.never_sent:10d} {a.mistimed:8d} {h.resyncs:7d} "
              f"{h.bytes_dropped:9d}")  # fmt: skip
    if args.decoder_events:
        print(f"\ndecoder alone: {args.decoder_events} garbage runs per kind and seed")
        print(f"{'kind':10} {'seed':>4} {'nodes':>8} {'delivered':>9} {'never sent':>10} {'per run':>8} "
              f"{'misplaced':>9} {'before 3/2/1':>18} {'after 1/2/3':>18}")  # fmt: skip
        for kind in args.kinds.split(","):
            for seed in (int(x) for x in args.seeds.split(",")):
                r = decoder_sweep(args.decoder_events, kind, seed)
                before = "/".join(f"{x:.1%}" for x in r.before)
                after = "/".join(f"{x:.1%}" for x in r.after)
                print(f"{kind:10} {seed:4d} {r.sent:8d} {r.delivered / r.sent:9.2%} {r.never_sent:10d} "
                      f"{r.never_sent / r.runs:8.1e} {r.misplaced:9d} {before:>18} {after:>18}")  # fmt: skip


if __name__ == "__main__":
    main()

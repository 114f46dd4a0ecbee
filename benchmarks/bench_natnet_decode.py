"""NatNet decoding time, worst cases and fuzz corpus: is every datagram a few milliseconds?

    python benchmarks/bench_natnet_decode.py [--mutations N]

The worst cases are the largest datagrams NatNet can carry (65 535 payload bytes) filled
with the smallest items of each kind (marker names of one byte, unlabeled markers, rigid
bodies, labeled markers), plus the 4.1 model-definition packet that used to loop for 50
minutes. The fuzz corpus is ``tests/test_natnet_fuzz.py``'s, larger. Prints the median, p99
and max per datagram, and the ratio to decoding the real Motive 2.1 frame in this process.
"""

from __future__ import annotations

import argparse
import contextlib
import struct
import sys
import time
from pathlib import Path

import numpy as np

from hilloc.devices.natnet import protocol as n

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from test_natnet_fuzz import DATA, corpus, decode  # noqa: E402

MAX_PAYLOAD = 65535


def timed(datagram: bytes, version: n.Version, repeat: int) -> list[float]:
    out = []
    for _ in range(repeat):
        t = time.perf_counter()
        with contextlib.suppress(n.ProtocolError):
            decode(datagram, version)
        out.append(time.perf_counter() - t)
    return out


def worst_cases() -> list[tuple[str, n.Version, bytes]]:
    v41, v30 = (4, 1), (3, 0)
    tail = n.FrameOfData(frame_number=1).encode(v41)
    head = len(tail)
    k = (MAX_PAYLOAD - head) // 12
    many_markers = n.FrameOfData(frame_number=1, unlabeled_markers=((0.0, 0.0, 0.0),) * k)
    k = (MAX_PAYLOAD - head) // n.RigidBody.SIZE
    body = n.RigidBody(1, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0), 0.0, 1)
    many_bodies = n.FrameOfData(frame_number=1, rigid_bodies=(body,) * k)
    k = (MAX_PAYLOAD - head) // n.LabeledMarker.SIZE
    labeled = n.LabeledMarker(1, (0.0, 0.0, 0.0), 0.01, 0, 0.0)
    many_labeled = n.FrameOfData(frame_number=1, labeled_markers=(labeled,) * k)
    k = MAX_PAYLOAD - 64
    names = n.ModelDefinitions((n.MarkerSetDescription("m", ("",) * k),))
    return [
        (f"{len(many_markers.unlabeled_markers)} unlabeled markers (4.1)", v41, many_markers.encode(v41)),
        (f"{len(many_bodies.rigid_bodies)} rigid bodies (4.1)", v41, many_bodies.encode(v41)),
        (f"{len(many_labeled.labeled_markers)} labeled markers (4.1)", v41, many_labeled.encode(v41)),
        (f"{k} one-byte marker names (3.0)", v30, names.encode(v30)),
        ("the issue's 4.1 model definitions", v41, bytes.fromhex("ffffff7f03000000f8ffffff")),
        ("count 2^31-1 of unlabeled markers (4.1)", v41, tail[:12] + struct.pack("<i", 0x7FFFFFFF) + tail[16:]),
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mutations", type=int, default=100_000, help="per version (default 100000)")
    args = parser.parse_args()
    real = (DATA / "mocapframe_packet_v3.bin").read_bytes()
    baseline = float(np.median(timed(real, (3, 0), 2000)))
    print(f"real Motive 2.1 frame ({len(real)} bytes): median {baseline * 1e6:.1f} us (the baseline)")
    for name, version, payload in worst_cases():
        message = n.MessageId.MODEL_DEF if "model" in name or "names" in name else n.MessageId.FRAME_OF_DATA
        datagram = struct.pack("<HH", int(message), len(payload) & 0xFFFF) + payload
        times = np.array(timed(datagram, version, 20))
        print(f"{name} ({len(datagram)} bytes): median {np.median(times) * 1e3:.2f} ms, "
              f"max {times.max() * 1e3:.2f} ms, x{np.median(times) / baseline:.0f} the baseline")  # fmt: skip
    for version in n.SUPPORTED:
        datagrams = corpus(version, args.mutations, seed=1)
        times = np.array([timed(d, version, 1)[0] for d in datagrams])
        print(f"fuzz NatNet {version[0]}.{version[1]}: {len(datagrams)} datagrams, "
              f"median {np.median(times) * 1e6:.1f} us, "
              f"p99 {np.percentile(times, 99) * 1e6:.1f} us, max {times.max() * 1e3:.2f} ms")  # fmt: skip


if __name__ == "__main__":
    main()

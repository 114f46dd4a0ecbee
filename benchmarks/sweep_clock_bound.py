"""Adversarial sweep of the cross-host clock bound (review 7), through ``RemoteReader``'s own
exchange and decoding (no network: a scripted session and service clock).

Per case: clocks of magnitude 10 s, 2e7 s (a monotonic clock after 231 days) or 1.8e9 s
(seconds since the epoch) on either side; a drift up to 99 ppm either way (the bound is 100);
up to 8 exchanges with asymmetric delays (0 to 0.3 s each way, often 0: the reading at either
end of the round trip, where the interval is tight); then scans stamped from 5 s before to
30 s after the last exchange. Every sample's and both ends' true service time (the instant the
node's clock read the stamp, in rationals) must lie within the scan's ``time_bound_s`` of its
time on the service's clock, decided exactly::

    PYTHONPATH=. python benchmarks/sweep_clock_bound.py --cases 3000
"""

from __future__ import annotations

import argparse
import json
import math
import random
from fractions import Fraction as F

import numpy as np

from hilloc.config import TransportConfig
from hilloc.frames import LidarScan
from hilloc.live.recording import encode_message, scan_message
from hilloc.transport.readers import RemoteReader

MAGNITUDES = (10.0, 2.0e7, 1.8e9)


class Reply:
    pass


class ScriptedSession:
    """Answers a clock query with ``reading`` (set before each exchange)."""

    def __init__(self) -> None:
        self.reading = 0.0

    def get(self, key, **_):
        reply = Reply()
        reply.ok = Reply()
        reply.ok.key_expr = key
        reply.ok.payload = Reply()
        body = json.dumps({"clock_s": self.reading, "clock_id": "node"}).encode()
        reply.ok.payload.to_bytes = lambda: body
        return [reply]


class ScriptedClock:
    def __init__(self) -> None:
        self.times: list[float] = []

    def __call__(self) -> float:
        return self.times.pop(0)


def delay(rng: random.Random) -> F:
    return F(0) if rng.random() < 0.3 else F(rng.uniform(0.0, 0.3))


def case(rng: random.Random, transport: TransportConfig) -> tuple[int, int, float]:
    """(samples checked, samples outside their bound, the smallest margin / bound)."""
    l0, n0 = rng.choice(MAGNITUDES) * rng.uniform(1, 1.5), rng.choice(MAGNITUDES) * rng.uniform(1, 1.5)
    rate = F(1, 10**4) * rng.choice((-1, 1)) if rng.random() < 0.3 else F(rng.uniform(-99e-6, 99e-6))

    def remote(local: F) -> F:
        return F(n0) + (1 + rate) * (local - F(l0))

    def local_of(reading: float) -> F:
        return F(l0) + (F(reading) - F(n0)) / (1 + rate)

    session, clock = ScriptedSession(), ScriptedClock()
    reader = RemoteReader(session, transport, "lidar", "lidar1", clock=clock)
    t = F(l0)
    for _ in range(rng.randint(1, 8)):
        sent = float(t)
        read_at = F(sent) + delay(rng)
        session.reading = float(remote(read_at))
        received = float(read_at + delay(rng))
        while F(received) < read_at:
            received = math.nextafter(received, math.inf)
        if not F(sent) <= local_of(session.reading) <= F(received):
            continue  # the node's float reading stands for an instant outside the round trip
        clock.times = [sent, received]
        reader._synchronize()
        t = F(received) + F(rng.uniform(0.0, 3.0))
    if not reader.offset.known:
        return 0, 0, math.inf
    start = F(reader.offset.anchor_s) + F(rng.uniform(-5.0, 30.0))
    stamps = np.array([float(remote(start + F(k, 140))) for k in range(20)])
    scan = LidarScan("lidar1", "AB" * 16, float(stamps[0]), float(stamps[-1]), 1e9, np.zeros(20), np.full(20, 2.0),
                     np.full(20, 40, dtype=np.uint8), stamps)  # fmt: skip
    frame = reader._decode(encode_message(scan_message(scan)))
    if frame is None:
        return 0, 0, math.inf  # refused: the bound is above max_clock_bound_s
    bound = F(frame.time_bound_s)
    pairs = [*zip(stamps, frame.sample_times_s, strict=True), (stamps[0], frame.t_start_s),
             (stamps[-1], frame.t_end_s)]  # fmt: skip
    errors = [abs(F(float(local)) - local_of(float(stamp))) for stamp, local in pairs]
    return len(pairs), sum(e > bound for e in errors), float(min((bound - e) / bound for e in errors))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int, default=2000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    rng = random.Random(args.seed)
    transport = TransportConfig("lab", (), (), max_clock_bound_s=math.inf)
    checked = outside = 0
    margin = math.inf
    for _ in range(args.cases):
        n, bad, m = case(rng, transport)
        checked, outside, margin = checked + n, outside + bad, min(margin, m)
    print(f"{args.cases} cases: {checked} stamps checked exactly, {outside} outside their bound; "
          f"smallest margin {margin:.3g} of the bound")  # fmt: skip
    return 1 if outside else 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Review 7 (the cross-host clock bound and the several-robot tracker): each finding as a test.

Containment is decided exactly (``exact_oracle``: rationals on the float vertices)."""

import json
import math
import time
from fractions import Fraction as F
from pathlib import Path

import numpy as np
import pytest

from hilloc.config import TransportConfig, load_calibration, load_hardware
from hilloc.frames import LidarScan
from hilloc.live.pipeline import LabPipeline
from hilloc.live.recording import encode_message, scan_message
from hilloc.perception.bar_detector import BarDetection
from hilloc.transport import keys
from hilloc.transport.readers import RemoteReader

from exact_oracle import contains

ROOT = Path(__file__).resolve().parents[1]
HARDWARE = ROOT / "hardware" / "lab.toml"
CALIBRATION = ROOT / "calibration" / "lab.toml"


def fast_calibration(tmp_path, hardware, v_max: float):
    path = tmp_path / "calibration.toml"
    path.write_text(CALIBRATION.read_text().replace("max_speed_mps = 0.10", f"max_speed_mps = {v_max}"))
    return load_calibration(path, hardware)


def test_the_restart_after_an_empty_set_allows_for_the_clock_bound(tmp_path):
    """Input: v_max 5 m/s; all three lidars see the marker at m0 = (0.15, -0.76) without noise,
    stamped t0 = 10 s with clock bound b = 0.2 s (seen at t0 - b: within the bound); the marker
    then moves at v_max along -x; at t1 = 10.01 s lidar1 reports a detection no set allows (5 m
    away: that one scan breaks its assumptions), the set empties and restarts from what all
    lidars' last scans but one allow. Expected: the restart set holds the marker at t1 (lidars 2
    and 3 are honest, their age t1 - t0 plus the clock bound b). Seen: the restart grew each scan
    by v_max (t1 - t0) only, the clock bound left out: the marker, 1.05 m from m0, was outside
    (restart set x >= -0.074 m, marker at x = -0.9 m)."""
    hardware = load_hardware(HARDWARE)
    calibration = fast_calibration(tmp_path, hardware, 5.0)
    pipeline = LabPipeline(hardware, calibration)
    m0, t0, t1, bound = (0.15, -0.76), 10.0, 10.01, 0.2
    for h in hardware.lidars:
        c = calibration.lidar(h.lidar_id)
        dx, dy = m0[0] - c.x_m, m0[1] - c.y_m
        seen = BarDetection(h.lidar_id, math.atan2(dy, dx) - c.heading_rad, math.hypot(dx, dy), t0, 4,
                            time_bound_s=bound)  # fmt: skip
        assert pipeline.fold(h.lidar_id, [seen]).status.ok
    result = pipeline.fold("lidar1", [BarDetection("lidar1", 0.0, 5.0, t1, 4)])
    assert not result.status.ok and result.reinitialized and pipeline.global_restarts == 1
    moved = 5 * (F(t1) - F(t0) + F(bound))  # v_max times the true time since the honest scans
    assert contains(pipeline.localizer.state.markers[0], (F(m0[0]) - moved, F(m0[1])))


class FakeSample:
    def __init__(self, payload: bytes, attachment: bytes | None) -> None:
        self.payload = FakeBytes(payload)
        self.attachment = None if attachment is None else FakeBytes(attachment)


class FakeBytes:
    def __init__(self, data: bytes) -> None:
        self.data = data

    def to_bytes(self) -> bytes:
        return self.data


class SilentSession:
    """A Zenoh session where no node answers clock queries; samples are pushed by the test."""

    def __init__(self) -> None:
        self.subscribers = {}

    def declare_subscriber(self, key, callback):
        self.subscribers[key] = callback
        return self

    def undeclare(self) -> None:
        pass

    def get(self, key, **_):
        return []


def test_a_sample_without_a_clock_id_before_any_exchange_is_refused_not_a_reader_error():
    """Input: a remote lidar reader whose node never answered a clock query gets a scan sample
    without an attachment (no clock id: an old node, a bridge, another participant). Expected: it
    is refused and counted ``unsynchronized`` (no clock measured it). Seen: ``None == None`` let it
    through to ``ClockOffset.to_local``, which raised "no clock exchange yet"; the reader thread
    recorded a ValueError as its device error and reconnected."""
    session = SilentSession()
    transport = TransportConfig("lab", (), ())
    reader = RemoteReader(session, transport, "lidar", "lidar1").start()
    try:
        deadline = time.monotonic() + 5
        while keys.scan_key("lab", "lidar1") not in session.subscribers and time.monotonic() < deadline:
            time.sleep(0.01)
        n = 5
        scan = LidarScan("lidar1", "AB" * 16, 1.0, 1.1, 1e9, np.linspace(-1, 1, n), np.full(n, 2.0),
                         np.full(n, 40, dtype=np.uint8), np.linspace(1.0, 1.1, n))  # fmt: skip
        session.subscribers[keys.scan_key("lab", "lidar1")](FakeSample(encode_message(scan_message(scan)), None))
        while reader.health().unsynchronized == 0 and reader.health().last_error is None:
            assert time.monotonic() < deadline
            time.sleep(0.01)
        health = reader.health()
        assert health.unsynchronized == 1 and health.frames == 0, health
        assert health.last_error is None or "ValueError" not in health.last_error, health.last_error
    finally:
        reader.stop()


def test_two_nodes_answering_one_clock_key_are_refused():
    """Input: two processes answer the clock queries of lidar1 (two nodes started for one lidar,
    e.g. a second host given the wrong ``--id``), each with its own clock id, over real Zenoh on
    loopback. Expected (readers.py: "N nodes answer; expected one"): no exchange is taken, so the
    samples of neither are put on the service's clock. Seen: Zenoh's default consolidation keeps
    one reply per key expression, so the reader saw one answer, measured that node and took its
    samples: the check could never fire."""
    zenoh = pytest.importorskip("zenoh")
    from hilloc.transport.node import NodeClock
    from hilloc.transport.zenoh_bus import free_loopback_endpoint, zenoh_config

    endpoint = free_loopback_endpoint()
    service = zenoh.open(zenoh_config((endpoint,), ()))
    nodes = [zenoh.open(zenoh_config((), (endpoint,))) for _ in range(2)]
    clock_key = keys.clock_key("lab", "lidar/lidar1")
    queryables = [s.declare_queryable(clock_key, NodeClock().answer) for s in nodes]
    reader = None
    try:
        deadline = time.monotonic() + 10
        while len([r for r in service.get(clock_key, timeout=0.5, consolidation=zenoh.ConsolidationMode.NONE)
                   if r.ok is not None]) < 2:  # fmt: skip
            assert time.monotonic() < deadline, "the two queryables never answered together"
        reader = RemoteReader(service, TransportConfig("lab", (), (), clock_sync_interval_s=0.1), "lidar",
                              "lidar1").start()  # fmt: skip
        time.sleep(0.6)
        health = reader.health()
        assert health.clock_exchanges == 0 and health.clock_id is None, health
        assert "2 nodes answer" in (health.last_error or ""), health.last_error
    finally:
        if reader is not None:
            reader.stop()
        for q in queryables:
            q.undeclare()
        for s in [*nodes, service]:
            s.close()


class NodeSession(SilentSession):
    """A Zenoh session with one node answering clock queries from ``node_clock`` (its id ``id``)."""

    def __init__(self, node_clock, clock_id: str) -> None:
        super().__init__()
        self.node_clock, self.clock_id = node_clock, clock_id

    def get(self, key, **_):
        class Reply:
            pass

        reply = Reply()
        reply.ok = Reply()
        reply.ok.key_expr = key
        reply.ok.payload = FakeBytes(json.dumps({"clock_s": self.node_clock(), "clock_id": self.clock_id}).encode())
        return [reply]


def test_every_sample_of_a_scan_is_within_its_bound_not_only_the_ends():
    """Input: the service's clock stands at 1000 s during an exchange; the node's clock reads
    R(L) = 5000 + (1 + 99e-6) (L - 1000) (drift inside the 100 ppm bound), so the exchange pins the
    offset to 4000 s; then a scan arrives with t_start = t_end = 5000.001 s and a sample stamped
    5002 s (a sample time outside [t_start, t_end]: nothing in the message forbids it). Expected
    (docs/soundness.md: "b is taken at the later of its first and last sample ... the ends bound
    every sample in between"): every sample's true service time within ``time_bound_s`` of its
    stamp on the service's clock. Seen: the bound was taken at t_start and t_end only (about
    1e-7 s), and the stray sample, 2 s from the exchange, was 1.98e-4 s off."""
    rate = F(99, 10**6)

    def true_local(remote: float) -> F:
        return 1000 + (F(remote) - 5000) / (1 + rate)

    session = NodeSession(lambda: 5000.0, "node-a")
    reader = RemoteReader(session, TransportConfig("lab", (), ()), "lidar", "lidar1", clock=lambda: 1000.0).start()
    try:
        deadline = time.monotonic() + 5
        while keys.scan_key("lab", "lidar1") not in session.subscribers or reader.health().clock_exchanges == 0:
            assert time.monotonic() < deadline
            time.sleep(0.01)
        stamps = np.array([5000.001, 5000.001, 5002.0])
        scan = LidarScan("lidar1", "AB" * 16, 5000.001, 5000.001, 1e9, np.zeros(3), np.full(3, 2.0),
                         np.full(3, 40, dtype=np.uint8), stamps)  # fmt: skip
        session.subscribers[keys.scan_key("lab", "lidar1")](FakeSample(encode_message(scan_message(scan)), b"node-a"))
        frame = reader.frames.get(timeout=5)
        for stamp, local in zip(stamps, frame.sample_times_s, strict=True):
            assert abs(F(local) - true_local(stamp)) <= F(frame.time_bound_s), (stamp, local, frame.time_bound_s)
    finally:
        reader.stop()


@pytest.mark.parametrize("ppm", [100.0, 50.0, 30.0, 0.1])
def test_the_drift_used_is_at_least_the_drift_bound(ppm):
    """Input: ``clock_drift_ppm`` = 100 (the default), 50, 30, 0.1. Expected: every rounding of
    the clock bound outward (docs/soundness.md), the rate used first of all: at least ppm / 1e6.
    Seen: ``ppm * 1e-6`` rounds twice to nearest, 100 ppm to 9.999999999999999e-05, 8.8e-21 below
    1e-4 (the bound's one-ulp pads happened to cover it: the sweep of benchmarks/sweep_clock_bound.py
    at exactly 100 ppm came within 5.6e-12 of the bound)."""
    from hilloc.transport.clock import ClockOffset

    assert F(ClockOffset(ppm).drift) >= F(ppm) / 10**6


def test_a_service_that_did_not_run_its_reader_does_not_report_the_node_gone():
    """A node publishing at 20 Hz; the service's reader loop does not run for 2 s (a loaded or
    paused host: here its clock jumps 2 s while the node is quiet for 0.2 s). That is not the
    node falling silent for the 1-s node timeout: no disconnect (found by the flaky-test audit
    under SIGSTOP/SIGCONT: healthy nodes reported gone). A node that really stops is still
    reported gone."""
    jump = [0.0]
    session = SilentSession()
    reader = RemoteReader(session, TransportConfig("lab", (), ()), "lidar", "lidar1",
                          clock=lambda: time.monotonic() + jump[0]).start()  # fmt: skip
    key = keys.scan_key("lab", "lidar1")

    def publish(seconds: float) -> None:
        for _ in range(int(seconds / 0.05)):
            session.subscribers[key](FakeSample(b"{}", b"no-clock"))
            time.sleep(0.05)

    try:
        deadline = time.monotonic() + 5
        while key not in session.subscribers:
            assert time.monotonic() < deadline
            time.sleep(0.01)
        publish(0.5)
        time.sleep(0.1)
        jump[0] = 2.0  # the loop's next turn comes 2 s after its last
        time.sleep(0.1)
        publish(0.5)
        assert reader.health().connected and reader.health().disconnects == 0, reader.health()
        time.sleep(1.5)  # now the node is silent
        assert reader.health().disconnects == 1, reader.health()
    finally:
        reader.stop()

"""The lab over Zenoh on loopback: three lidar nodes and one mocap node, each its own process
against the emulators, the service subscribing (explicit tcp/127.0.0.1 endpoint, scouting
off); one node killed and restarted mid-run; foreign lab ids and unknown lidars refused and
counted; compared with the same emulated lab read directly."""

import io
import itertools
import re
import threading
import time
from dataclasses import replace
from pathlib import Path

import pytest

from hilloc.config import TransportConfig, load_calibration, load_hardware
from hilloc.live.recording import read_recording
from hilloc.live.service import replay, run_live
from hilloc.transport import keys
from hilloc.transport.zenoh_bus import free_loopback_endpoint, zenoh_config

from waiting import wait_until

zenoh = pytest.importorskip("zenoh")
pytest.importorskip("rerun")

ROOT = Path(__file__).resolve().parents[1]
HARDWARE = ROOT / "hardware" / "lab.toml"
CALIBRATION = ROOT / "calibration" / "lab.toml"
DURATION_S = 20.0
KILL_AT_S, DOWN_FOR_S = 8.0, 2.0


def intruder(endpoint: str, stop: threading.Event) -> None:
    """Another participant on the bus: samples for another lab, for a lidar the hardware file
    does not list, and one on a real key that no measured clock stamped; sent once the
    service's subscriber is known (a put before that reaches no one), on the bus to the end."""
    session = zenoh.open(zenoh_config((), (endpoint,)))  # retries until the service listens
    try:
        sent_on = (keys.scan_key("otherlab", "lidar1"), keys.scan_key("sim", "lidar9"), keys.scan_key("sim", "lidar3"))
        foreign, unknown, unstamped = (session.declare_publisher(key) for key in sent_on)
        wait_until(lambda: all(p.matching_status.matching for p in (foreign, unknown, unstamped)), timeout_s=60)
        for _ in range(5):
            foreign.put(b"{}")
            unknown.put(b"{}")
            time.sleep(0.05)
        unstamped.put(b"{}", attachment=b"not-a-clock-id")
        stop.wait()
    finally:
        session.close()


@pytest.fixture(scope="module")
def zenoh_run(tmp_path_factory):
    out_dir = tmp_path_factory.mktemp("zenoh")
    endpoint = free_loopback_endpoint()
    hardware = replace(load_hardware(HARDWARE), transport=TransportConfig("sim", (endpoint,), ()))
    calibration = load_calibration(CALIBRATION, hardware)
    stop = threading.Event()
    rogue = threading.Thread(target=intruder, args=(endpoint, stop), daemon=True)
    rogue.start()
    out = io.StringIO()
    summary = run_live(hardware, calibration, HARDWARE.read_text(), CALIBRATION.read_text(), out_dir, DURATION_S,
                       session="zenoh", sim=True, transport="zenoh", unplug=("lidar2", KILL_AT_S, DOWN_FOR_S),
                       out=out)  # fmt: skip
    stop.set()
    rogue.join(timeout=10)
    return summary, out.getvalue(), out_dir


def counters(text: str, key: str) -> dict[str, int]:
    line = next(line for line in text.splitlines() if line.startswith(f"zenoh {key}:"))
    return {name: int(n) for n, name in re.findall(r"(\d+) (frames|connects|disconnects|refused|unsynchronized|"
                                                   r"dropped|exchanges|resets)", line)}  # fmt: skip


def test_every_checked_step_contains_the_truth(zenoh_run):
    summary, text, _ = zenoh_run
    assert summary.steps >= 25, text
    assert summary.checked >= 20 and summary.empty_sets == 0, text
    assert summary.marker_contained == summary.checked and summary.body_contained == summary.checked, text


def test_the_killed_node_is_reported_gone_and_comes_back(zenoh_run):
    summary, text, out_dir = zenoh_run
    lidar2 = counters(text, keys.scan_key("sim", "lidar2"))
    assert lidar2["disconnects"] >= 1 and lidar2["connects"] >= 2, text
    assert lidar2["resets"] >= 1, text  # the new process has a new clock: measured afresh
    # Judged on the scans the service took in, on their own times (whether the bar is in a
    # lidar's view or not: a step needs the bar seen, and the robot can stay out of one
    # lidar's view for seconds).
    scans = {}
    for m in read_recording(out_dir / "zenoh.mcap"):
        if m.topic.endswith("/scan"):
            scans.setdefault(m.payload.lidar_id, []).append((m.payload.t_start_s, m.payload.t_end_s))

    def longest_silence(lidar: str) -> float:
        taken = sorted(scans[lidar])
        return max(b[0] - a[1] for a, b in itertools.pairwise(taken))

    assert longest_silence("lidar2") > DOWN_FOR_S  # killed, down for 2 s, restarted
    for other in ("lidar1", "lidar3"):
        # The others' nodes ran on: the same process (no new clock), and their scans without a
        # gap (a reader dates each sample by its place in the byte stream: a paused node leaves
        # none; measured 3 ms with the service paused 1.2 s every 4 s). Not "never reported
        # gone": the service says so of every node after 1 s without a sample, and a loaded
        # machine can pause the service itself for longer.
        assert counters(text, keys.scan_key("sim", other))["resets"] == 0, text
        assert longest_silence(other) < 1.0, other
    last = max(t for taken in scans.values() for _, t in taken)
    lidar2_last = max(t for _, t in scans["lidar2"])
    assert last - lidar2_last < 1.0, "lidar2's restarted node did not feed the service to the end"


def test_foreign_lab_ids_and_unknown_lidars_are_refused_and_counted(zenoh_run):
    _, text, _ = zenoh_run
    assert "refused 5 samples for other lab ids {'otherlab': 5}" in text, text
    assert "refused 5 samples of lidars not in the hardware file {'lidar9': 5}" in text, text
    assert counters(text, keys.scan_key("sim", "lidar3"))["unsynchronized"] >= 1, text


def test_scans_carry_their_clock_bound_and_replay_to_the_same_sets(zenoh_run, tmp_path):
    _, _, out_dir = zenoh_run
    log = out_dir / "zenoh.mcap"
    bounds = [m.payload.time_bound_s for m in read_recording(log) if m.topic.endswith("/scan")]
    assert bounds and all(0 < b <= 0.005 for b in bounds)
    summary, computed, recorded, report = replay(log, tmp_path / "replay.rrd")
    assert report.error is None and computed == recorded and len(computed) > 0


def test_the_same_lab_read_directly_contains_the_truth_too(zenoh_run, tmp_path):
    zenoh_summary, _, _ = zenoh_run
    hardware = load_hardware(HARDWARE)
    calibration = load_calibration(CALIBRATION, hardware)
    direct = run_live(hardware, calibration, HARDWARE.read_text(), CALIBRATION.read_text(), tmp_path, 10.0,
                      session="direct", sim=True)  # fmt: skip
    for s in (direct, zenoh_summary):
        assert s.checked > 0 and s.marker_contained == s.checked and s.body_contained == s.checked


def test_a_detecting_node_publishes_detections_on_its_own_clock(tmp_path):
    """`hilloc node lidar --detect` against one emulated lidar: the service's reader hands on
    (lidar id, time, detections) on its clock, each detection with its clock bound."""
    from hilloc.live.service import start_emulators
    from hilloc.transport.node import spawn
    from hilloc.transport.readers import RemoteReader, sim_transport
    from hilloc.transport.zenoh_bus import open_session

    hardware = load_hardware(HARDWARE)
    calibration = load_calibration(CALIBRATION, hardware)
    devices, emulators = start_emulators(hardware, calibration)
    transport = sim_transport(free_loopback_endpoint())
    session = open_session(transport)
    lidar = devices.lidars[0]
    node = spawn("lidar", HARDWARE, replace(transport, listen=(), connect=transport.listen), "--id", lidar.lidar_id,
                 "--port", lidar.port, "--detect", log=tmp_path / "node.log")  # fmt: skip
    reader = RemoteReader(session, transport, "lidar", lidar.lidar_id).start()
    try:
        deadline = time.monotonic() + 30
        batches = []  # a scan may hold no candidate (then an empty list): wait for three that do
        while sum(bool(b[2]) for b in batches) < 3 and time.monotonic() < deadline:
            try:
                batches.append(reader.frames.get(timeout=0.5))
            except Exception:  # noqa: BLE001 - queue.Empty: keep waiting
                continue
    finally:
        reader.stop()
        node.terminate()
        node.wait(timeout=10)
        session.close()
        for emulator in emulators:
            emulator.close()
    assert sum(bool(b[2]) for b in batches) == 3, (tmp_path / "node.log").read_text()
    now = time.monotonic()
    for lidar_id, time_s, detections in batches:
        assert lidar_id == "lidar1" and now - 30 < time_s <= now
        assert all(0 < d.time_bound_s <= 0.005 and d.time_s <= time_s + 0.005 for d in detections)

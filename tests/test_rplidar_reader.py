"""The real reader against the protocol-level emulator: decoding, faults, recovery, shutdown."""

import contextlib
import math
import queue
import threading
import time

import numpy as np
import pytest

from hilloc.devices.rplidar.audit import measure_line_noise
from hilloc.devices.rplidar.emulator import RPLidarEmulator
from hilloc.devices.rplidar.reader import RPLidarReader
from hilloc.simulation import lab
from hilloc.simulation.scene import Scene

from waiting import wait_until

SERIAL = bytes.fromhex("8A2C9A84C0E29BD1A5E09DF0D4664A15")


def collect(reader, count, timeout_s=10.0):
    scans, deadline = [], time.monotonic() + timeout_s
    while len(scans) < count and time.monotonic() < deadline:
        with contextlib.suppress(queue.Empty):
            scans.append(reader.frames.get(timeout=0.5))
    return scans


def truth_errors(emulator, scan, by_report=True):
    """For each decoded sample, the emulated sample it came from, sent within the 3 s before
    it arrived (a loaded machine delays arrivals, by a scheduler pause of a second or two): the one with
    the same reported (angle q6, distance q2), or, among those with its distance, the one
    with the nearest true direction (express scans, whose angles are interpolated). Returns
    the angle and range errors against the truth."""
    log = np.array([row for row in emulator.truth_log if math.isfinite(row[2])])
    angle_err, range_err = [], []
    for a, r, t in zip(scan.angles_rad, scan.ranges_m, scan.sample_times_s, strict=True):
        window = log[(log[:, 0] <= t + 1e-3) & (log[:, 0] >= t - 3.0)]
        q2 = round(r * 4000)
        if by_report:
            q6 = round((-math.degrees(a) % 360.0) * 64) % (360 * 64)
            hits = np.nonzero((window[:, 3] == q6) & (window[:, 4] == q2))[0]
            assert len(hits) >= 1, f"decoded sample ({a}, {r}) was never sent"
            k = int(hits[-1])
        else:
            hits = np.nonzero((window[:, 4].astype(int) & 0xFFFC) == q2)[0]
            assert len(hits) >= 1, f"decoded sample ({a}, {r}): no sample of that distance was sent"
            k = int(hits[np.argmin(np.abs(np.angle(np.exp(1j * (window[hits, 1] - a)))))])
        angle_err.append(float(np.angle(np.exp(1j * (a - window[k, 1])))))
        range_err.append(r - window[k, 2])
    return np.array(angle_err), np.array(range_err)


@pytest.fixture
def emulator():
    emu = RPLidarEmulator(Scene(), lab.LIDAR_POSES[0], SERIAL)
    emu.start()
    yield emu
    emu.close()


@pytest.mark.parametrize("mode", ["standard", "express"])
def test_decoded_scans_match_the_emulated_ranges(emulator, mode):
    reader = RPLidarReader("lidar1", emulator.url, scan_mode=mode, expected_serial=SERIAL.hex()).start()
    try:
        scans = collect(reader, 3)
    finally:
        reader.stop()
    assert len(scans) == 3
    per_rev = 1 / (
        emulator.sample_rate.standard_us * 1e-6 if mode == "standard" else emulator.sample_rate.express_us * 1e-6
    )
    # One revolution at 5.5 Hz (0.182 s), stamped on arrival: scheduling jitter of a loaded
    # machine (the emulator runs in this process) bunches a few ms of samples, and a scheduler
    # pause stretches the revolution it falls in: the median of the three.
    assert 0.14 < float(np.median([scan.t_end_s - scan.t_start_s for scan in scans])) < 0.23
    for scan in scans:
        assert abs(len(scan) - per_rev / emulator.rotation_hz) < 5
        assert np.all(np.diff(scan.sample_times_s) >= 0)
        angle_err, range_err = truth_errors(emulator, scan, by_report=mode == "standard")
        # quantisation: 1/64 deg in angle (q6; express interpolates q6 start angles and
        # truncates to q14), 1/4 mm in range (q2; express drops 2 more bits)
        angle_tol = math.radians(1 / 64) if mode == "standard" else math.radians(2 / 64 + 90 / 16384)
        assert np.abs(angle_err).max() <= angle_tol + 1e-9
        assert np.abs(range_err).max() <= (0.000126 if mode == "standard" else 0.000876)
    h = reader.health()
    assert h.device_serial == SERIAL.hex().upper() and h.bytes_dropped == 0 and h.resyncs == 0
    assert not reader.running and not h.connected


def test_bounded_noise_stays_inside_its_bounds():
    emu = RPLidarEmulator(Scene(), lab.LIDAR_POSES[1], SERIAL, bearing_bound_rad=math.radians(1), range_bound_m=0.02)
    emu.start()
    reader = RPLidarReader("lidar2", emu.url).start()
    try:
        scans = collect(reader, 2)
    finally:
        reader.stop()
        emu.close()
    angle_err, range_err = truth_errors(emu, scans[-1])
    assert np.abs(angle_err).max() <= math.radians(1 + 1 / 64) + 1e-9
    assert np.abs(range_err).max() <= 0.02 + 0.000126
    assert np.abs(range_err).max() > 0.01  # the noise is really there


def test_resynchronises_after_garbage_and_truncation(emulator):
    reader = RPLidarReader("lidar1", emulator.url).start()
    try:
        assert collect(reader, 1)
        emulator.inject_garbage(37)
        time.sleep(0.1)
        emulator.truncate_next_packet()
        time.sleep(0.1)
        emulator.inject_garbage(5)
        time.sleep(0.3)
        while not reader.frames.empty():
            reader.frames.get_nowait()
        scans = collect(reader, 2)
    finally:
        reader.stop()
    h = reader.health()
    assert h.resyncs >= 1 and h.bytes_dropped >= 5
    assert len(scans) == 2
    # Nothing decoded from the garbage: every sample after it was really sent.
    for scan in scans:
        _, range_err = truth_errors(emulator, scan)
        assert np.abs(range_err).max() <= 0.000126


def test_reconnects_after_unplug(emulator):
    reader = RPLidarReader("lidar1", emulator.url, timeout_s=0.5, reconnect_delay_s=0.2).start()
    try:
        assert collect(reader, 1)
        emulator.unplug(1.5)
        time.sleep(1.5)
        while not reader.frames.empty():
            reader.frames.get_nowait()
        t_back = time.monotonic()
        scans = collect(reader, 2, timeout_s=5.0)
        recovered_in = time.monotonic() - t_back
    finally:
        reader.stop()
    h = reader.health()
    assert len(scans) == 2, h
    assert h.connects >= 2 and h.disconnects >= 2
    assert recovered_in < 3.0
    assert h.last_error is not None


def test_times_out_on_a_stalled_device_and_recovers(emulator):
    reader = RPLidarReader("lidar1", emulator.url, timeout_s=0.4).start()
    try:
        assert collect(reader, 1)
        emulator.stall(1.0)
        time.sleep(1.2)
        scans = collect(reader, 2, timeout_s=5.0)
    finally:
        reader.stop()
    h = reader.health()
    assert h.timeouts >= 1 and "no scan data" in (h.last_error or "")
    assert len(scans) == 2


def test_full_queue_keeps_the_newest_and_counts_drops(emulator):
    reader = RPLidarReader("lidar1", emulator.url, queue_size=1).start()
    try:
        wait_until(lambda: reader.health().scans >= 4)  # no one takes from the queue meanwhile
    finally:
        reader.stop()
    h = reader.health()
    assert h.scans >= 4 and h.scans_dropped >= h.scans - 2
    assert reader.frames.qsize() == 1


def test_wrong_serial_is_a_clear_error(emulator):
    reader = RPLidarReader("lidar3", emulator.url, expected_serial="00" * 16, reconnect_delay_s=0.1).start()
    wait_until(lambda: reader.health().last_error)
    reader.stop()
    err = reader.health().last_error
    assert f"has serial {SERIAL.hex().upper()}, expected {'00' * 16}" in err
    assert reader.frames.empty()


def test_unreachable_port_is_named_and_no_thread_is_left():
    before = threading.active_count()
    reader = RPLidarReader("lidar1", "socket://127.0.0.1:9", reconnect_delay_s=0.05).start()
    wait_until(lambda: reader.health().last_error)
    reader.stop()
    assert "cannot open port 'socket://127.0.0.1:9'" in reader.health().last_error
    assert not reader.running and threading.active_count() == before


def test_missing_port_is_a_config_error():
    with pytest.raises(ValueError, match="port is empty"):
        RPLidarReader("lidar1", "")


def test_on_a_pty_the_dtr_ioctl_fails_and_is_counted_not_fatal():
    import os

    master, slave = os.openpty()
    try:
        reader = RPLidarReader("lidar1", os.ttyname(slave), timeout_s=0.3, reconnect_delay_s=0.1).start()
        wait_until(lambda: reader.health().dtr_unavailable and "GET_INFO" in (reader.health().last_error or ""))
        reader.stop()
    finally:
        os.close(master)
        os.close(slave)
    h = reader.health()
    assert h.dtr_unavailable >= 1
    assert "GET_INFO" in h.last_error  # nothing answers on the other end: a timeout, named
    assert not reader.running


def test_emulator_keeps_within_the_baud_rate(emulator):
    """Bytes a second over 1 s windows. A window this process did not run through (a loaded
    host paused it: the sleep overran) is not counted, nor the one after it, which gets the
    bytes held up in the socket meanwhile."""
    reader = RPLidarReader("lidar1", emulator.url).start()
    rates, after_a_pause = [], False
    try:
        assert collect(reader, 1)
        deadline = time.monotonic() + 30
        while len(rates) < 2 and time.monotonic() < deadline:
            before, t0 = reader.health().bytes_received, time.monotonic()
            time.sleep(1.0)
            elapsed = time.monotonic() - t0
            paused = elapsed > 1.1
            if not paused and not after_a_pause:
                rates.append((reader.health().bytes_received - before) / elapsed)
            after_a_pause = paused
    finally:
        reader.stop()
    assert len(rates) == 2
    for rate in rates:
        assert 0.8 * 10000 < rate <= 1.05 * 115200 / 10  # 2000 nodes/s x 5 bytes, under 8N1 at 115200


@pytest.mark.parametrize("mode", ["standard", "express"])
def test_line_noise_never_yields_a_sample_that_was_not_sent(mode):
    """The short version of benchmarks/bench_rplidar_garbage.py (20 s per mode there)."""
    run = measure_line_noise(mode, seconds=3.0, rate_hz=8.0)
    assert run.garbage_runs >= 10 and run.health.resyncs >= 5
    assert run.audit.sent > 3000 and run.audit.never_sent == 0
    # a garbage run costs about 3 standard nodes (of 2000/s), or 2 capsules (64 of 4000 samples/s)
    assert run.audit.fraction_delivered > (0.95 if mode == "standard" else 0.75)


def test_a_lost_start_flag_does_not_merge_two_turns():
    reader = RPLidarReader("lidar1", "socket://127.0.0.1:9", queue_size=8)
    nodes = []
    for turn in range(3):
        for k in range(360):
            angle = (k + 0.5) % 360 if turn != 2 else (k + 359.9) % 360  # turn 2: flagged just before 360
            start = k == 0 and turn != 1  # turn 1's flagged node was lost
            nodes.append((start, 47, angle, 1000.0, turn + k / 360))
    nodes.append((True, 47, 0.2, 1000.0, 3.0))
    reader._assemble(nodes, None, "S")
    scans = [reader.frames.get_nowait() for _ in range(reader.frames.qsize())]
    assert [len(s) for s in scans] == [360, 360, 360]


def test_a_node_read_past_0_deg_before_the_flag_does_not_split_a_turn():
    reader = RPLidarReader("lidar1", "socket://127.0.0.1:9", queue_size=8)
    nodes = [(k == 0, 47, k + 0.5, 1000.0, k / 360) for k in range(360)]
    nodes += [(False, 47, 0.3, 1000.0, 1.0)]  # bearing noise: already past 0 deg ...
    nodes += [(k == 0, 47, k + 0.9, 1000.0, 1 + (k + 1) / 360) for k in range(360)]  # ... then the flag
    nodes.append((True, 47, 0.2, 1000.0, 3.0))
    reader._assemble(nodes, None, "S")
    assert [len(reader.frames.get_nowait()) for _ in range(reader.frames.qsize())] == [360, 361]

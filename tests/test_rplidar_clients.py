"""The emulator against clients no one here wrote (pyrplidar, on the emulator's pty), and
its request parser against cut and stray requests."""

import contextlib
import itertools
import math
import queue
import time

import pytest
import serial

from hilloc.devices.rplidar import protocol as p
from hilloc.devices.rplidar.emulator import RPLidarEmulator
from hilloc.devices.rplidar.reader import RPLidarReader
from hilloc.simulation import lab
from hilloc.simulation.scene import Scene

pyrplidar = pytest.importorskip("pyrplidar")

SERIAL = bytes.fromhex("8A2C9A84C0E29BD1A5E09DF0D4664A15")


@pytest.fixture
def pty_emulator():
    emu = RPLidarEmulator(Scene(), lab.LIDAR_POSES[0], SERIAL, pty=True)
    emu.start()
    yield emu
    emu.close()


def _stop(lidar):
    """Stop the scan and throw away its tail, which pyrplidar leaves unread: until the line has
    been quiet for 0.2 s (the emulator took the STOP; a loaded machine may take a while)."""
    lidar.stop()
    port = lidar.lidar_serial._serial
    quiet_since = deadline = time.monotonic()
    deadline += 20.0
    while time.monotonic() - quiet_since < 0.2 and time.monotonic() < deadline:
        if port.in_waiting:
            port.reset_input_buffer()
            quiet_since = time.monotonic()
        time.sleep(0.01)


def test_pyrplidar_on_the_pty(pty_emulator, capsys):
    lidar = pyrplidar.PyRPlidar()
    lidar.connect(port=pty_emulator.url, baudrate=115200, timeout=3)
    try:
        info = lidar.get_info()
        assert (info.model, info.firmware_major, info.firmware_minor, info.hardware) == (0x18, 1, 29, 7)
        assert info.serialnumber == SERIAL.hex().upper()
        health = lidar.get_health()
        assert (health.status, health.error_code) == (0, 0)
        rate = lidar.get_samplerate()
        assert (rate.t_standard, rate.t_express) == (500, 250)
        modes = lidar.get_scan_modes()
        assert [(m.name, m.us_per_sample / 256, m.max_distance / 256, m.ans_type) for m in modes] == [
            ("Standard", 500, 12, 0x81),  # what an A1M8 on firmware 1.29 lists (the emulator's sources)
            ("Express", 250, 12, 0x82),
            ("Boost", 126, 12, 0x84),
            ("Sensitivity", 126, 12, 0x84),
        ]
        assert lidar.get_scan_mode_typical() == 3

        scan = list(itertools.islice(lidar.start_scan()(), 600))
        _stop(lidar)
        sent = {(row[3], row[4]) for row in pty_emulator.truth_log}
        measured = [(round(m.angle * 64), round(m.distance * 4)) for m in scan if m.distance > 0]
        assert len(measured) > 300 and set(measured) <= sent

        express = list(itertools.islice(lidar.start_scan_express(1)(), 600))
        _stop(lidar)
    finally:
        lidar.disconnect()
    capsules = [c for c in pty_emulator.capsule_log if c is not None]
    decoded = [
        n
        for a, b in itertools.pairwise(capsules)
        for n in p.capsule_nodes(p.ExpressCapsule.decode(a), p.ExpressCapsule.decode(b))
        if n.distance_q2
    ]
    got = [(m.angle, m.distance) for m in express if m.distance > 0]
    assert len(got) > 300
    # both decode the same q6 angle; pyrplidar reports it as is, we as q14 (truncated)
    want = decoded[: len(got)]
    assert [d for _, d in got] == [n.distance_mm for n in want]
    assert max(abs(a - n.angle_deg) for (a, _), n in zip(got, want, strict=True)) < 1 / 64
    capsys.readouterr()  # pyrplidar prints as it goes


def test_the_hilloc_reader_on_the_pty(pty_emulator):
    reader = RPLidarReader("lidar1", pty_emulator.url, expected_serial=SERIAL.hex()).start()
    scans = []
    try:
        deadline = time.monotonic() + 10
        while len(scans) < 2 and time.monotonic() < deadline:
            with contextlib.suppress(queue.Empty):
                scans.append(reader.frames.get(timeout=0.5))
    finally:
        reader.stop()
    assert len(scans) == 2 and all(len(s) > 300 for s in scans)
    assert reader.health().dtr_unavailable >= 1  # a pty has no modem lines: counted, not fatal


@pytest.mark.parametrize("stray", [b"\xa5\xa5", b"\xa5\x82\x19", b"\xa5\x84\x06\x71\x00\x00", b"\xa5"])
def test_a_cut_or_stray_request_times_out_and_the_next_is_answered(stray):
    emu = RPLidarEmulator(Scene(), lab.LIDAR_POSES[0], SERIAL)
    port = serial.serial_for_url(emu.start(), timeout=10.0)  # an answer comes at once; a loaded machine is slow
    try:
        port.write(stray + p.encode_request(p.Command.GET_INFO))
        descriptor = p.ResponseDescriptor.decode(port.read(7))
        assert descriptor == p.DESCRIPTORS[p.Command.GET_INFO]
        assert p.DeviceInfo.decode(port.read(20)).serial_number == SERIAL
        port.write(p.encode_request(p.Command.GET_HEALTH))
        assert p.ResponseDescriptor.decode(port.read(7)) == p.DESCRIPTORS[p.Command.GET_HEALTH]
        assert port.read(3) == b"\x00\x00\x00"
    finally:
        port.close()
        emu.close()
    assert emu.requests_abandoned >= 1


def test_lidar_conf_answers_follow_the_sdk_layout():
    emu = RPLidarEmulator(Scene(), lab.LIDAR_POSES[0], SERIAL, rotation_hz=5.5)
    port = serial.serial_for_url(emu.start(), timeout=10.0)  # an answer comes at once; a loaded machine is slow

    def conf(conf_type, mode=None):
        payload = p.LidarConf(conf_type, b"" if mode is None else mode.to_bytes(2, "little")).encode()
        port.write(p.encode_request(p.Command.GET_LIDAR_CONF, payload))
        descriptor = p.ResponseDescriptor.decode(port.read(7))
        assert (descriptor.send_mode, descriptor.data_type) == (p.SendMode.SINGLE, p.DataType.LIDAR_CONF)
        answer = p.LidarConf.decode(port.read(descriptor.length))
        assert answer.conf_type == conf_type
        return answer.data

    try:
        assert conf(0x01) == (330).to_bytes(2, "little") + b"\x00\x00"  # rpm, pwm reference
        assert conf(0x70) == b"\x04\x00"
        assert conf(0x7C) == b"\x03\x00"  # Sensitivity, as a firmware 1.29 A1 answers
        assert conf(0x71, 1) == (250 * 256).to_bytes(4, "little")
        assert conf(0x71, 3) == (126 * 256).to_bytes(4, "little")
        assert conf(0x74, 0) == (12 * 256).to_bytes(4, "little")
        assert [conf(0x75, m) for m in range(4)] == [b"\x81", b"\x82", b"\x84", b"\x84"]
        assert conf(0x7F, 1) == b"Express\x00" and conf(0x7F, 2) == b"Boost\x00"
        assert conf(0x7F, 3) == b"Sensitivity\x00"
        port.write(p.encode_request(p.Command.GET_LIDAR_CONF, p.LidarConf(0x71, b"\x07\x00").encode()))
        port.timeout = 1.0
        assert port.read(7) == b""  # no mode 7: silence, as for any entry the device does not know
    finally:
        port.close()
        emu.close()


def test_the_standalone_emulator_prints_its_port(capsys):
    from hilloc.devices.rplidar.emulator import main

    assert main(["--pty", "--seconds", "0.2"]) == 0
    assert capsys.readouterr().out.startswith("/dev/pts/")


@pytest.mark.parametrize("mode", [2, 3])
def test_boost_and_sensitivity_stream_ultra_capsules(mode):
    """EXPRESS_SCAN with the Boost or Sensitivity mode id: descriptor 0x84 and 132-byte ultra
    capsules; decoded as Slamtec's SDK does, every sample is one the emulator measured along its
    reported angle, its range within the noise bound plus the format's quantisation step."""
    emu = RPLidarEmulator(Scene(), lab.LIDAR_POSES[0], SERIAL, range_bound_m=0.02)
    port = serial.serial_for_url(emu.start(), timeout=10.0)  # 30 capsules take 0.5 s at the baud rate
    try:
        port.write(p.encode_request(p.Command.EXPRESS_SCAN, bytes((mode, 0, 0, 0, 0))))
        descriptor = p.ResponseDescriptor.decode(port.read(7))
        data = port.read(30 * p.UltraCapsule.SIZE)
        port.write(p.encode_request(p.Command.STOP))
    finally:
        port.close()
        emu.close()
    assert (descriptor.length, descriptor.send_mode, descriptor.data_type) == (132, p.SendMode.MULTIPLE, 0x84)
    capsules = [p.UltraCapsule.decode(data, k * 132) for k in range(30)]
    assert capsules[0].new_scan and not any(c.new_scan for c in capsules[1:])
    nodes = [n for a, b in itertools.pairwise(capsules) for n in p.ultra_capsule_nodes(a, b)]
    truth = list(emu.truth_log)[: len(nodes)]
    assert [(n.angle_z_q14, n.distance_q2) for n in nodes] == [((q6 << 8) // 90, q2) for _, _, _, q6, q2 in truth]
    returns = [(q2 / 4000, r, math.radians(q6 / 64), d) for _, d, r, q6, q2 in truth if q2]
    assert len(returns) > 0.9 * len(nodes)
    for reported, true_range, device_rad, direction in returns:
        step_m = 2.0 ** p.varbitscale_decode(p.varbitscale_encode(round(reported * 1000)))[1] / 1000
        assert abs(reported - true_range) <= 0.02 + step_m + 0.0005  # noise, the format's step, 1 mm rounding
        assert abs(math.remainder(direction + device_rad, 2 * math.pi)) < 1e-12  # measured along its angle
    assert sum(n.start for n in nodes) >= 1  # 29 capsules of 96 at 7.9 k/s: 0.35 s, two turns at 5.5 Hz


def test_varbitscale_round_trip():
    for mm in range(p.ULTRA_MAX_MM + 1):
        decoded, level = p.varbitscale_decode(p.varbitscale_encode(mm))
        assert mm - (1 << level) < decoded <= mm
    with pytest.raises(p.ProtocolError):
        p.varbitscale_encode(p.ULTRA_MAX_MM + 1)

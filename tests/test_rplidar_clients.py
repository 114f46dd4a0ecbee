"""The emulator against clients no one here wrote (pyrplidar, on the emulator's pty), and
its request parser against cut and stray requests."""

import contextlib
import itertools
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
    lidar.stop()
    time.sleep(0.05)
    lidar.lidar_serial._serial.reset_input_buffer()  # pyrplidar leaves the scan's tail unread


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
            ("Standard", 500, 12, 0x81),
            ("Express", 250, 12, 0x82),
        ]
        assert lidar.get_scan_mode_typical() == 1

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
    port = serial.serial_for_url(emu.start(), timeout=1.0)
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
    port = serial.serial_for_url(emu.start(), timeout=1.0)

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
        assert conf(0x70) == b"\x02\x00"
        assert conf(0x7C) == b"\x01\x00"
        assert conf(0x71, 1) == (250 * 256).to_bytes(4, "little")
        assert conf(0x74, 0) == (12 * 256).to_bytes(4, "little")
        assert conf(0x75, 0) == b"\x81" and conf(0x75, 1) == b"\x82"
        assert conf(0x7F, 1) == b"Express\x00"
        port.write(p.encode_request(p.Command.GET_LIDAR_CONF, p.LidarConf(0x71, b"\x07\x00").encode()))
        assert port.read(7) == b""  # no mode 7: silence, as for any entry the device does not know
    finally:
        port.close()
        emu.close()


def test_the_standalone_emulator_prints_its_port(capsys):
    from hilloc.devices.rplidar.emulator import main

    assert main(["--pty", "--seconds", "0.2"]) == 0
    assert capsys.readouterr().out.startswith("/dev/pts/")

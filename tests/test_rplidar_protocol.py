"""RPLidar wire structures: decoded as real devices' bytes demand, encoded back to the same bytes."""

import sys
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from hilloc.devices.rplidar import protocol as p

sys.path.insert(0, str(Path(__file__).parent / "data"))
from rplidar_express_capsules import CAPSULES, EXPECTED  # noqa: E402


def test_express_capsules_from_a_real_device_decode_to_the_recorded_measurements():
    capsules = [p.ExpressCapsule.decode(raw) for raw in CAPSULES]
    for i, expected in enumerate(EXPECTED):
        nodes = p.capsule_nodes(capsules[i], capsules[i + 1])
        got = [[1 if n.start else 2, n.quality << 2, n.angle_z_q14, n.distance_q2] for n in nodes]
        assert got == expected, f"capsule {i}"


def test_express_capsules_encode_to_the_captured_bytes():
    for raw in CAPSULES:
        assert p.ExpressCapsule.decode(raw).encode() == raw


def test_express_capsule_checksum_and_sync_are_checked():
    raw = bytearray(CAPSULES[0])
    raw[40] ^= 0x01
    assert not p.ExpressCapsule.is_valid_frame(raw)
    with pytest.raises(p.ProtocolError, match="checksum"):
        p.ExpressCapsule.decode(raw)
    raw = bytearray(CAPSULES[0])
    raw[0] = 0x1C
    with pytest.raises(p.ProtocolError, match="sync"):
        p.ExpressCapsule.decode(raw)


@pytest.mark.parametrize(
    ("raw", "length", "mode", "data_type"),
    [
        ("A5 5A 05 00 00 40 81", 5, p.SendMode.MULTIPLE, 0x81),  # SCAN, quoted from RPLidar issue threads
        ("A5 5A 04 00 00 00 15", 4, p.SendMode.SINGLE, 0x15),  # GET_SAMPLERATE (pyrplidar's tests)
        ("A5 5A 84 00 00 40 84", 0x84, p.SendMode.MULTIPLE, 0x84),  # pyrplidar's tests
        ("A5 5A 14 00 00 00 04", 20, p.SendMode.SINGLE, 0x04),  # GET_INFO
    ],
)
def test_response_descriptors(raw, length, mode, data_type):
    d = p.ResponseDescriptor.decode(bytes.fromhex(raw))
    assert (d.length, d.send_mode, d.data_type) == (length, mode, data_type)
    assert d.encode() == bytes.fromhex(raw)


def test_request_packets():
    assert p.encode_request(p.Command.STOP) == b"\xa5\x25"
    assert p.encode_request(p.Command.RESET) == b"\xa5\x40"
    assert p.encode_request(p.Command.GET_INFO) == b"\xa5\x50"
    assert p.express_scan_request() == bytes.fromhex("A5 82 05 00 00 00 00 00 22")


def test_health_error_code_is_little_endian():
    h = p.DeviceHealth.decode(bytes((2, 0x01, 0x80)))
    assert h.status == p.HealthStatus.ERROR and h.error_code == 0x8001


@given(st.booleans(), st.integers(0, 63), st.integers(0, 360 * 64 - 1), st.integers(0, 0xFFFF))
def test_scan_node_round_trip(start, quality, angle_q6, distance_q2):
    node = p.ScanNode(start, quality, angle_q6, distance_q2)
    raw = node.encode()
    assert p.ScanNode.is_valid_frame(raw)
    assert p.ScanNode.decode(raw) == node


def test_scan_node_consistency_bits_are_checked():
    raw = bytearray(p.ScanNode(True, 10, 1000, 4000).encode())
    raw[0] |= 0b11  # S and not-S both set
    with pytest.raises(p.ProtocolError, match="offset 0"):
        p.ScanNode.decode(raw)


def test_truncated_structures_name_what_is_missing():
    with pytest.raises(p.ProtocolError, match="device info: expected 20 bytes, got 3"):
        p.DeviceInfo.decode(b"abc")
    with pytest.raises(p.ProtocolError, match="expected sync A5 5A"):
        p.ResponseDescriptor.decode(b"\x00" * 7)

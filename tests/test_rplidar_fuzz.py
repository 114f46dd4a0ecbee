"""Fuzzing the RPLidar codec: 10 k+ inputs per decoder, only ProtocolError ever comes out."""

import sys
from pathlib import Path

import numpy as np
import pytest

from hilloc.devices.rplidar import protocol as p
from hilloc.devices.rplidar.stream import ExpressScanStream, StandardScanStream

sys.path.insert(0, str(Path(__file__).parent / "data"))
from rplidar_express_capsules import CAPSULES  # noqa: E402

INPUTS = 12_000

SEEDS = {
    "descriptor": [d.encode() for d in p.DESCRIPTORS.values()],
    "info": [bytes(range(20))],
    "health": [bytes((0, 0, 0)), bytes((2, 1, 0x80))],
    "rate": [bytes((0xF4, 1, 0xFA, 0))],
    "node": [p.ScanNode(True, 47, 1000, 4000).encode()],
    "capsule": list(CAPSULES),
    "conf": [p.LidarConf(0x71, b"\x01\x00").encode()],
    "ultra": [p.UltraCapsule(100 * 64, False, tuple(p.UltraCabin(1000 + k, -3, 0x1FF) for k in range(32))).encode()],
}


def inputs(kind, rng):
    """Random bytes of every short length, and valid structures with bytes flipped, cut or added."""
    seeds = SEEDS[kind]
    for k in range(INPUTS):
        if k % 2:
            yield rng.integers(0, 256, int(rng.integers(0, 100)), dtype=np.uint8).tobytes()
            continue
        raw = bytearray(seeds[k % len(seeds)])
        for _ in range(int(rng.integers(1, 4))):
            action = int(rng.integers(0, 3))
            if action == 0 and raw:
                raw[int(rng.integers(0, len(raw)))] = int(rng.integers(0, 256))
            elif action == 1 and raw:
                del raw[int(rng.integers(0, len(raw))) :]
            else:
                raw += rng.integers(0, 256, int(rng.integers(1, 8)), dtype=np.uint8).tobytes()
        yield bytes(raw)


DECODERS = {
    "descriptor": p.ResponseDescriptor.decode,
    "info": p.DeviceInfo.decode,
    "health": p.DeviceHealth.decode,
    "rate": p.SampleRate.decode,
    "node": lambda raw: (p.ScanNode.is_valid_frame(raw), p.ScanNode.is_valid_frame(raw, 3), p.ScanNode.decode(raw)),
    "capsule": lambda raw: (p.ExpressCapsule.is_valid_frame(raw), p.ExpressCapsule.decode(raw)),
    "conf": lambda raw: p.LidarConf.decode(raw).mode_id,
    "ultra": lambda raw: (p.UltraCapsule.is_valid_frame(raw), p.ultra_capsule_nodes(*[p.UltraCapsule.decode(raw)] * 2)),
}


@pytest.mark.parametrize("kind", sorted(DECODERS))
def test_decoders_raise_only_protocol_error(kind):
    rng = np.random.default_rng(sorted(DECODERS).index(kind))
    errors = 0
    for raw in inputs(kind, rng):
        try:
            DECODERS[kind](raw)
        except p.ProtocolError:
            errors += 1
    assert 0 < errors < INPUTS  # both outcomes reached: the fuzzing is not vacuous


def test_the_issues_leaks_are_protocol_errors():
    with pytest.raises(p.ProtocolError, match="status 3 at byte 0"):
        p.DeviceHealth.decode(b"\x03\x00\x00")
    with pytest.raises(p.ProtocolError, match="send mode 2"):
        p.ResponseDescriptor.decode(bytes.fromhex("A55A0000008004"))
    assert p.ScanNode.is_valid_frame(b"\x3e") is False


@pytest.mark.parametrize("stream_type", [StandardScanStream, ExpressScanStream])
def test_scan_streams_take_any_bytes(stream_type):
    rng = np.random.default_rng(5)
    stream = stream_type()
    samples = []
    for _ in range(INPUTS):
        samples += stream.feed(rng.integers(0, 256, int(rng.integers(0, 64)), dtype=np.uint8).tobytes())
    assert stream.position > 300_000 and samples == []  # random bytes never pass for measurements


def test_request_parser_takes_any_bytes_and_recovers():
    rng = np.random.default_rng(9)
    parser = p.RequestParser(timeout_s=0.05)
    now = 0.0
    for _ in range(INPUTS):
        now += float(rng.uniform(0, 0.02))
        for request in parser.feed(rng.integers(0, 256, int(rng.integers(0, 16)), dtype=np.uint8).tobytes(), now):
            assert 0 <= request.command <= 255 and len(request.payload) <= 255
    assert parser.feed(b"", now + 1.0) == []  # whatever was partial has timed out
    assert parser.feed(b"\xa5\x50", now + 1.0) == [p.Request(0x50)]

"""Scan stream resynchronisation: the issue's cases, byte for byte; nothing is ever invented."""

import sys
from pathlib import Path

import numpy as np
import pytest

from hilloc.devices.rplidar import protocol as p
from hilloc.devices.rplidar.stream import ExpressScanStream, StandardScanStream

sys.path.insert(0, str(Path(__file__).parent / "data"))
from rplidar_express_capsules import CAPSULES, EXPECTED  # noqa: E402


def nodes(count, first_deg=10.0, step_deg=0.99):
    return [
        p.ScanNode(False, 47, round((first_deg + k * step_deg) * 64), 4000 + 8 * k).encode() for k in range(count)
    ]


def decode_all(stream, data, chunk=None):
    out = []
    chunk = chunk or len(data)
    for k in range(0, len(data), chunk):
        out += stream.feed(data[k : k + chunk])
    return out


def as_frames(samples):
    return [p.ScanNode(s.start, s.quality, round(s.angle_deg * 64), round(s.distance_mm * 4)).encode() for s in samples]


def test_garbage_between_two_frames_is_not_taken_for_a_sample():
    garbage = bytes.fromhex("FF FF 3D 5B 12 34 56")
    trap = p.ScanNode.decode(garbage, 2)  # passes the protocol's own checks
    assert (round(trap.angle_deg, 3), trap.distance_mm) == (36.703, 5517.0)
    sent = nodes(40, first_deg=30.0)
    data = b"".join(sent[:20]) + garbage + b"".join(sent[20:])
    for chunk in (None, 1, 7):
        got = as_frames(decode_all(StandardScanStream(), data, chunk))
        assert set(got) <= set(sent), "a sample that was never sent"
        assert not any(s.start for s in decode_all(StandardScanStream(), data, chunk))  # no split revolution
        # one node before the break and two after it are unconfirmed at their far ends; the
        # last few wait for more bytes
        assert got == sent[:19] + sent[22 : 22 + len(got) - 19] and len(got) >= 30


def test_a_node_cut_by_garbage_is_dropped_and_its_neighbours_kept():
    sent = nodes(40)
    cut = sent[20]
    rng = np.random.default_rng(7)
    for trial in range(300):
        garbage = rng.integers(0, 256, int(rng.integers(1, 30)), dtype=np.uint8).tobytes()
        at = int(rng.integers(1, 5))
        data = b"".join(sent[:20]) + cut[:at] + garbage + cut[at:] + b"".join(sent[21:])
        got = as_frames(decode_all(StandardScanStream(), data, 11))
        assert set(got) <= set(sent), f"trial {trial}: invented a sample"
        assert got[:19] == sent[:19]


def test_garbage_before_the_first_node_and_at_stream_start():
    sent = nodes(30)
    assert as_frames(decode_all(StandardScanStream(), b"".join(sent))) == sent[:28]  # the descriptor is a boundary
    data = bytes.fromhex("3D 5B 12 34 56") + b"".join(sent)  # a plausible node, then the real ones
    stream = StandardScanStream()
    got = as_frames(decode_all(stream, data))
    assert got == sent[2:28]
    assert stream.resyncs == 1 and stream.bytes_dropped == 15


def _in_order_once(got, sent):
    return got == sorted(set(got), key=sent.index)


@pytest.mark.parametrize("shift", range(5))
def test_replayed_nodes_are_not_taken_for_a_new_run(shift):
    """Bytes of nodes sent 20 nodes earlier (aligned or not) form a run of valid, continuous
    nodes; they do not continue the angle sequence, so nothing of them comes out."""
    sent = nodes(60, first_deg=30.0)
    replay = b"".join(sent[10:18])[shift:]
    data = b"".join(sent[:30]) + replay + b"".join(sent[30:])
    for chunk in (None, 7):
        got = as_frames(decode_all(StandardScanStream(), data, chunk))
        assert set(got) <= set(sent) and _in_order_once(got, sent)  # each sent node once, in order
        assert sent[40] in got  # the stream after the replay is delivered again


def _forged(angle_deg, distance_q2=9000):
    return p.ScanNode(False, 47, round(angle_deg * 64), distance_q2).encode()


def test_a_forged_node_continuous_with_one_neighbour_only_is_not_delivered():
    """The guarantee in the module doc: a window that passes the protocol's checks but does not
    continue the angle sequence on both sides is never delivered, nor the node before it."""
    sent = nodes(40, first_deg=30.0)  # 0.99 deg apart
    before, after = p.ScanNode.decode(sent[19]).angle_deg, p.ScanNode.decode(sent[20]).angle_deg
    for angle in (before + 5.0, after - 4.0, before - 3.1, after + 3.1):
        forged = _forged(angle)
        data = b"".join(sent[:20]) + forged + b"".join(sent[20:])
        got = as_frames(decode_all(StandardScanStream(), data, 3))
        assert forged not in got and set(got) <= set(sent), angle
    # a node cut by garbage after its angle bytes: its head reads as a node of the right angle, with
    # garbage for distance, and the next window continues from it but not into the node after
    cut = sent[20]
    for at in (3, 4):
        head = cut[:at] + bytes((0xFF, 0xFF))[: 5 - at]  # 16 m: far from the node before
        tail = _forged(p.ScanNode.decode(cut).angle_deg + 5.0)[: 5 - (5 - at)]
        data = b"".join(sent[:20]) + head + tail + cut[at:] + b"".join(sent[21:])
        got = as_frames(decode_all(StandardScanStream(), data, 5))
        assert set(got) <= set(sent), at


def test_a_node_between_its_neighbours_is_what_a_device_sends():
    """Why 0 cannot be proven for every stream: 5 garbage bytes that pass both check bits and lie
    between the angles of their neighbours are, byte for byte, a node a device sends (here with
    twice the sample rate). A decoder that dropped them would drop real nodes."""
    sent = nodes(40, first_deg=30.0)
    forged = _forged((p.ScanNode.decode(sent[19]).angle_deg + p.ScanNode.decode(sent[20]).angle_deg) / 2)
    device = sent[:20] + [forged] + sent[20:]
    got = as_frames(decode_all(StandardScanStream(), b"".join(device)))
    assert forged in got and got == device[: len(got)]


def _capsule(start_deg, new_scan=False, distance_q2=4000):
    cabins = tuple(p.Cabin(distance_q2, distance_q2 + 4, 0) for _ in range(16))
    return p.ExpressCapsule(round(start_deg * 64), new_scan, cabins).encode()


def _express(capsules, chunk=None):
    stream = ExpressScanStream()
    return decode_all(stream, b"".join(capsules), chunk), stream


def _pair_angles(a, b):
    return [n.angle_deg for n in p.capsule_nodes(p.ExpressCapsule.decode(a), p.ExpressCapsule.decode(b))]


def test_express_bad_capsule_resets_the_chain():
    capsules = [_capsule(10 + 15.8 * k) for k in range(6)]
    bad = bytearray(capsules[3])
    bad[40] ^= 0x10
    samples, stream = _express(capsules[:3] + [bytes(bad)] + capsules[4:], chunk=13)
    expected = _pair_angles(capsules[0], capsules[1]) + _pair_angles(capsules[1], capsules[2])
    expected += _pair_angles(capsules[4], capsules[5])
    assert [s.angle_deg for s in samples] == expected  # (2, 4) never paired across the bad capsule
    assert stream.chain_resets == 1


@pytest.mark.parametrize("garbage", [b"\x00", b"\xa5", bytes.fromhex("A5 5A 05 00 00 40 81")])
def test_express_garbage_between_capsules_resets_the_chain(garbage):
    capsules = [_capsule(100 + 15.8 * k) for k in range(5)]
    samples, stream = _express(capsules[:3] + [garbage] + capsules[3:])
    expected = _pair_angles(capsules[0], capsules[1]) + _pair_angles(capsules[1], capsules[2])
    expected += _pair_angles(capsules[3], capsules[4])
    assert [s.angle_deg for s in samples] == expected
    assert stream.bytes_dropped == len(garbage) and stream.resyncs == 1


def test_express_start_angle_beyond_360_deg_is_rejected():
    beyond = bytearray(_capsule(0))
    beyond[2:4] = (0x8000 | round(396.5 * 64) & 0x7FFF).to_bytes(2, "little")[:1] + bytes(((round(396.5 * 64) >> 8),))
    body = bytes(beyond[2:])
    checksum = p.ExpressCapsule.checksum_of(body)
    beyond = bytes((0xA0 | (checksum & 0xF), 0x50 | (checksum >> 4))) + body
    assert p.ExpressCapsule.is_valid_frame(beyond)  # checksum-valid ...
    with pytest.raises(p.ProtocolError, match="start angle 396.500 deg"):
        p.ExpressCapsule.decode(beyond)  # ... but no angle
    capsules = [_capsule(350), beyond, _capsule(5), _capsule(20.8)]
    samples, _ = _express(capsules)
    assert [s.angle_deg for s in samples] == _pair_angles(capsules[2], capsules[3])


def test_express_real_capsules_decode_through_the_stream():
    samples, stream = _express(CAPSULES, chunk=50)
    got = [[1 if s.start else 2, s.quality << 2, round(s.angle_deg * 16384 / 90), 0] for s in samples]
    want = [[n[0], n[1], n[2], 0] for capsule in EXPECTED for n in capsule]
    assert got == want and stream.bytes_dropped == 0
    assert [s.distance_mm * 4 for s in samples] == [n[3] for capsule in EXPECTED for n in capsule]


def test_the_audit_finds_a_sample_that_was_never_sent():
    from types import SimpleNamespace

    from hilloc.devices.rplidar.audit import audit_standard

    truth = [(0.0, 0.0, 1.0, 64 * 10, 4000), (0.01, 0.0, 1.0, 64 * 11, 4004)]
    angles = -np.radians([10.0, 11.0, 36.703125])
    scan = SimpleNamespace(angles_rad=angles, ranges_m=np.array([1.0, 1.001, 5.517]),
                           sample_times_s=np.array([0.0, 0.01, 0.02]), t_start_s=0.0, t_end_s=0.02)  # fmt: skip
    audit = audit_standard(truth, [scan])
    assert (audit.delivered, audit.never_sent, audit.sent) == (3, 1, 2)

"""NatNet packets: the real Motive 2.1 datagrams decode to what OptiTrack's client read, and
re-encode to the same bytes; every supported version round-trips."""

from pathlib import Path

import pytest

from hilloc.devices.natnet import protocol as n

#: Real Motive 2.1 datagrams (BSD-3, see LICENSE.python_natnet there), bytes as captured.
DATA = Path(__file__).parent / "data" / "natnet-motive2.1"
V3 = (3, 0)


def load(name):
    raw = (DATA / name).read_bytes()
    message, payload = n.split_packet(raw)
    return raw, message, payload


@pytest.fixture(autouse=True)
def _need_data():
    if not DATA.is_dir():
        pytest.fail(f"test data missing: {DATA}")


def test_connect_and_discovery():
    for name, message in (
        ("connect_packet_v3.bin", n.MessageId.CONNECT),
        ("discovery_packet_v3.bin", n.MessageId.DISCOVERY),
    ):
        raw, mid, payload = load(name)
        assert mid == message
        c = n.Connect.decode(payload)
        assert c.sender.name == "NatNetLib"
        assert c.sender.app_version[:2] == (3, 0) and c.sender.natnet_version[:2] == (3, 0)
        assert n.packet(mid, c.encode()) == raw


def test_server_info():
    raw, mid, payload = load("serverinfo_packet_v3.bin")
    s = n.ServerInfo.decode(payload)
    assert s.sender.name == "Motive" and s.sender.app_version[:2] == (2, 1) and s.sender.version == (3, 0)
    assert (s.clock_frequency_hz, s.data_port, s.multicast, s.multicast_address) == (
        3312787,
        1511,
        True,
        "239.255.42.99",
    )
    assert n.packet(mid, s.encode()) == raw


def test_request_model_definitions_is_empty():
    raw, mid, payload = load("requestmodeldef_packet_v3.bin")
    assert mid == n.MessageId.REQUEST_MODEL_DEF and payload == b""
    assert n.packet(n.MessageId.REQUEST_MODEL_DEF, b"") == raw


def test_model_definitions():
    raw, mid, payload = load("modeldef_packet_v3.bin")
    m = n.ModelDefinitions.decode(payload, V3)
    body, quad, everything = m.datasets
    assert isinstance(body, n.RigidBodyDescription)
    assert (body.name, body.body_id, body.parent_id, body.offset) == ("RaceQuad", 2, -1, (0.0, 0.0, 0.0))
    assert len(body.marker_positions) == 5 and body.marker_labels == (0,) * 5
    assert body.marker_positions[0] == pytest.approx((0.16115899, 0.0350516, -0.0321813), abs=1e-7)
    assert body.marker_positions[-1] == pytest.approx((-0.0580382, -0.0319419, -0.136807), abs=1e-7)
    assert (quad.name, quad.marker_names) == ("RaceQuad", tuple(f"Marker{k}" for k in range(1, 6)))
    assert (everything.name, everything.marker_names) == ("all", tuple(f"RaceQuad_{k}" for k in range(1, 6)))
    assert n.packet(mid, m.encode(V3)) == raw


def test_frame_of_data():
    raw, mid, payload = load("mocapframe_packet_v3.bin")
    f = n.FrameOfData.decode(payload, V3)
    assert f.frame_number == 162734 and f.marker_sets == ()
    assert len(f.unlabeled_markers) == 5
    assert f.unlabeled_markers[0] == pytest.approx((0.1272162, 1.5050275, -0.8858284), abs=1e-7)
    assert f.unlabeled_markers[-1] == pytest.approx((0.3213989, 1.4146513, -0.7529538), abs=1e-7)
    (body,) = f.rigid_bodies
    assert body.body_id == 2 and body.tracking_valid
    assert body.position == pytest.approx((0.1744466, 1.4471314, -0.7343040), abs=1e-7)
    assert body.orientation == pytest.approx((-0.05459423, 0.5099482, 0.04370357, -0.8573577), abs=1e-7)
    assert body.mean_error == pytest.approx(0.0005152203, rel=1e-6)
    assert f.skeletons == () and len(f.labeled_markers) == 6
    first, last = f.labeled_markers[0], f.labeled_markers[-1]
    assert (first.model_id, first.marker_index, first.params) == (2, 1, 10)
    assert first.position == pytest.approx((0.1272162, 1.5050275, -0.8858284), abs=1e-7)
    assert first.size == pytest.approx(0.02143982, rel=1e-6) and first.residual == pytest.approx(0.0002074828, rel=1e-6)
    assert (last.model_id, last.marker_index, last.params) == (0, 50007, 18)
    assert last.position == pytest.approx((0.1708117, 1.5076591, -0.8402346), abs=1e-7)
    assert last.size == pytest.approx(0.02015734, rel=1e-6) and last.residual == pytest.approx(0.0005593782, rel=1e-6)
    assert f.force_plates == () and f.devices == () and (f.timecode, f.timecode_subframe) == (0, 0)
    assert f.timestamp_s == pytest.approx(1356.117, abs=1e-3)
    assert (f.camera_mid_exposure_ticks, f.data_received_ticks, f.transmit_ticks) == (
        1416497730518,
        1416497745808,
        1416497748722,
    )
    assert f.params == 0
    assert n.packet(mid, f.encode(V3)) == raw


def test_frame_with_an_occluded_marker():
    raw, mid, payload = load("mocapframe_packet_occluded_v3.bin")
    f = n.FrameOfData.decode(payload, V3)
    assert [m.marker_index for m in f.labeled_markers] == [2, 3, 4, 5]
    assert [m.occluded for m in f.labeled_markers] == [True, False, False, False]
    assert n.packet(mid, f.encode(V3)) == raw


def test_echo():
    raw, mid, payload = load("echorequest_packet_v3.bin")
    assert n.EchoRequest.decode(payload).client_timestamp == 278554190
    assert n.packet(mid, n.EchoRequest.decode(payload).encode()) == raw
    raw, mid, payload = load("echoresponse_packet_v3.bin")
    e = n.EchoResponse.decode(payload)
    assert (e.request_timestamp, e.received_timestamp) == (278554190, 1416498545924)
    assert n.packet(mid, e.encode()) == raw


@pytest.mark.parametrize("version", n.SUPPORTED)
def test_every_supported_version_round_trips(version):
    # Values exactly representable as float32, so a round trip compares equal.
    frame = n.FrameOfData(
        frame_number=42,
        marker_sets=(("robot", ((0.125, 0.25, 0.375),)),),
        unlabeled_markers=((1.0, 2.0, 3.0),),
        rigid_bodies=(n.RigidBody(3, (0.5, 0.125, -0.25), (0.0, 0.5, 0.0, 0.75), 0.0009765625, 1),),
        labeled_markers=(n.LabeledMarker((3 << 16) | 1, (0.5, 0.25, -0.25), 0.015625, 10, 0.0009765625),),
        force_plates=(n.AnalogDevice(1, ((1.0, 2.0),)),),
        timestamp_s=12.5,
        transmit_ticks=99,
        precision_timestamp=(7, 8) if version >= (4, 1) else (0, 0),
    )
    raw = frame.encode(version)
    assert n.FrameOfData.decode(raw, version) == frame
    models = n.ModelDefinitions((n.RigidBodyDescription("robot", 3, -1, (0.0, 0.0, 0.0), ((0.125, 0.0, 0.0),), (0,)),))
    back = n.ModelDefinitions.decode(models.encode(version), version)
    assert back.rigid_bodies()["robot"].body_id == 3


def test_sizes_make_4_1_frames_longer_than_4_0():
    frame = n.FrameOfData(frame_number=1)
    assert len(frame.encode((4, 1))) == len(frame.encode((4, 0))) + 7 * 4 + 8 + 8


def test_malformed_packets_name_the_offset():
    raw, _, payload = load("mocapframe_packet_v3.bin")
    with pytest.raises(n.ProtocolError, match=r"rigid body count 1 at offset 72 does not fit the 24 bytes left"):
        n.FrameOfData.decode(payload[:100], V3)
    with pytest.raises(n.ProtocolError, match="header says 332 payload bytes, 331 arrived"):
        n.split_packet(raw[:-1])
    with pytest.raises(n.ProtocolError, match="not supported"):
        n.FrameOfData.decode(payload, (2, 9))

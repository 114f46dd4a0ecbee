"""The NatNet decoder against hostile datagrams: only ``ProtocolError``, in bounded time.

Seeds are the real Motive 2.1 captures (NatNet 3.0) and, for every supported version, frames
and model definitions with every section filled; each is mutated 10 000+ times (bit flips,
overwritten bytes, extreme int32 counts and sizes, truncation, extension, splices). A decoder
that loops or reads backwards on a size trips the per-test deadline.
"""

from __future__ import annotations

import contextlib
import random
import signal
import struct
from pathlib import Path

import pytest

from hilloc.devices.natnet import protocol as n

DATA = Path(__file__).parent / "data" / "natnet-motive2.1"
MUTATIONS_PER_VERSION = 10_000
#: Generous: the whole corpus decodes in about a second; only a hang reaches it.
DEADLINE_S = 60
EXTREMES = (0x7FFFFFFF, -0x80000000, -1, -8, -4, 0x10000, 0xFFFF, 1 << 24)


def sample_frame(version: n.Version) -> n.FrameOfData:
    body = n.RigidBody(3, (0.5, 0.125, -0.25), (0.0, 0.5, 0.0, 0.75), 0.0009765625, 1)
    return n.FrameOfData(
        frame_number=42,
        marker_sets=(("robot", ((0.125, 0.25, 0.375), (1.0, 2.0, 3.0))), ("all", ((0.5, 0.5, 0.5),))),
        unlabeled_markers=((1.0, 2.0, 3.0), (4.0, 5.0, 6.0)),
        rigid_bodies=(body, n.RigidBody(4, (1.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0), 0.0, 0)),
        skeletons=((7, (body,)),),
        labeled_markers=(n.LabeledMarker((3 << 16) | 1, (0.5, 0.25, -0.25), 0.015625, 10, 0.0009765625),),
        force_plates=(n.AnalogDevice(1, ((1.0, 2.0), (3.0,))),),
        devices=(n.AnalogDevice(2, ((4.0,),)),),
        timestamp_s=12.5,
        transmit_ticks=99,
        precision_timestamp=(7, 8) if version >= (4, 1) else (0, 0),
        assets_raw=b"\x01\x00\x00\x00" * 3 if version >= (4, 1) else b"",
        asset_count=1 if version >= (4, 1) else 0,
    )


def sample_models() -> n.ModelDefinitions:
    body = n.RigidBodyDescription("robot", 3, -1, (0.0, 0.0, 0.0), ((0.125, 0.0, 0.0), (0.0, 0.125, 0.0)), (0, 0))
    return n.ModelDefinitions(
        (n.MarkerSetDescription("robot", ("m1", "m2")), body, n.SkeletonDescription("skel", 5, (body,)))
    )


def seeds(version: n.Version) -> list[bytes]:
    out = [
        n.packet(n.MessageId.FRAME_OF_DATA, sample_frame(version).encode(version)),
        n.packet(n.MessageId.FRAME_OF_DATA, n.FrameOfData(frame_number=1).encode(version, end_tag=False)),
        n.packet(n.MessageId.MODEL_DEF, sample_models().encode(version)),
    ]
    if version == (3, 0):
        out += [(DATA / p.name).read_bytes() for p in sorted(DATA.glob("*.bin"))]
    if version >= (4, 1):
        # A dataset of a type that is skipped by its size (a camera), as Motive 3 sends.
        skipped = struct.pack("<iii", 1, int(n.DatasetType.CAMERA), 8) + b"\0" * 8
        out.append(n.packet(n.MessageId.MODEL_DEF, skipped))
        # The packet from the issue: count 2^31-1, type 3, size -8.
        out.append(n.packet(n.MessageId.MODEL_DEF, bytes.fromhex("ffffff7f03000000f8ffffff")))
    return out


def mutate(datagram: bytes, rng: random.Random, pool: list[bytes]) -> bytes:
    data = bytearray(datagram)
    for _ in range(rng.randint(1, 4)):
        kind = rng.randrange(7)
        k = rng.randrange(max(1, len(data)))
        if kind == 0 and data:
            data[k] ^= 1 << rng.randrange(8)
        elif kind == 1 and data:
            data[k] = rng.randrange(256)
        elif kind == 2 and len(data) >= 4:
            k = min(k, len(data) - 4)
            data[k : k + 4] = struct.pack("<i", rng.choice(EXTREMES) if rng.random() < 0.7 else rng.randint(-99, 99))
        elif kind == 3:
            del data[k:]
        elif kind == 4:
            data[k:k] = rng.randbytes(rng.randint(1, 16))
        elif kind == 5:
            other = rng.choice(pool)
            j = rng.randrange(max(1, len(other)))
            data[k:] = other[j:]
        else:
            del data[k : k + rng.randint(1, 8)]
    # Keep the header's size right half of the time, so the payload decoder gets the input.
    if len(data) >= 4 and rng.random() < 0.5:
        data[2:4] = struct.pack("<H", (len(data) - 4) & 0xFFFF)
    return bytes(data)


def decode(datagram: bytes, version: n.Version) -> None:
    message, payload = n.split_packet(datagram)
    if message == n.MessageId.FRAME_OF_DATA:
        n.FrameOfData.decode(payload, version)
    elif message == n.MessageId.MODEL_DEF:
        n.ModelDefinitions.decode(payload, version)
    elif message == n.MessageId.SERVER_INFO:
        n.ServerInfo.decode(payload)
    elif message in (n.MessageId.CONNECT, n.MessageId.DISCOVERY):
        n.Connect.decode(payload)
    elif message == n.MessageId.ECHO_REQUEST:
        n.EchoRequest.decode(payload)
    elif message == n.MessageId.ECHO_RESPONSE:
        n.EchoResponse.decode(payload)


@contextlib.contextmanager
def deadline(seconds: int):
    """Fail (with the stack of wherever it hangs) instead of hanging."""

    def expired(*_):
        raise TimeoutError(f"decoding did not finish within {seconds} s")

    previous = signal.signal(signal.SIGALRM, expired)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


def corpus(version: n.Version, count: int, seed: int = 0) -> list[bytes]:
    rng = random.Random(f"{seed}-{version}")
    pool = seeds(version)
    return pool + [mutate(rng.choice(pool), rng, pool) for _ in range(count)]


@pytest.mark.parametrize("version", n.SUPPORTED)
def test_mutated_datagrams_raise_only_protocol_error(version):
    datagrams = corpus(version, MUTATIONS_PER_VERSION)
    decoded = rejected = 0
    with deadline(DEADLINE_S):
        for datagram in datagrams:
            try:
                decode(datagram, version)
                decoded += 1
            except n.ProtocolError:
                rejected += 1
    assert decoded + rejected == len(datagrams) > MUTATIONS_PER_VERSION
    # The mutations reach past the header: both outcomes occur, often.
    assert decoded > 500 and rejected > 5000


def test_the_issues_model_definition_packet_is_refused_at_once():
    with deadline(5), pytest.raises(n.ProtocolError, match=r"dataset count 2147483647 at offset 0 does not fit"):
        n.ModelDefinitions.decode(bytes.fromhex("ffffff7f03000000f8ffffff"), (4, 1))


@pytest.mark.parametrize(
    ("payload", "message"),
    [
        # one dataset of a skipped type (3, force plate) with byte size -8
        (struct.pack("<iii", 1, 3, -8), r"byte size of dataset 0 -8 at offset 8 is not in \[0, 0\]"),
        # one dataset claiming more bytes than there are
        (struct.pack("<iii", 1, 3, 100) + b"\0" * 8, r"byte size of dataset 0 100 at offset 8 is not in \[0, 8\]"),
    ],
)
def test_negative_and_oversized_model_sizes_are_refused(payload, message):
    with pytest.raises(n.ProtocolError, match=message):
        n.ModelDefinitions.decode(payload, (4, 1))


def test_negative_sizes_and_counts_in_4_1_frames_are_refused():
    good = n.FrameOfData(frame_number=1).encode((4, 1))
    # frame number, marker set count, marker set byte size: make the size -8
    negative_size = good[:8] + struct.pack("<i", -8) + good[12:]
    with pytest.raises(n.ProtocolError, match=r"marker set byte size -8 at offset 8 is not in"):
        n.FrameOfData.decode(negative_size, (4, 1))
    negative_count = good[:4] + struct.pack("<i", -1) + good[8:]
    with pytest.raises(n.ProtocolError, match=r"marker set count -1 at offset 4 does not fit"):
        n.FrameOfData.decode(negative_count, (4, 1))
    # The asset section's size, negative (it used to move the cursor backwards).
    frame = n.FrameOfData(frame_number=1, assets_raw=b"\0" * 4, asset_count=1)
    raw = frame.encode((4, 1))
    at = raw.index(struct.pack("<ii", 1, 4))
    with pytest.raises(n.ProtocolError, match=r"assets byte size -4 at offset \d+ is not in"):
        n.FrameOfData.decode(raw[: at + 4] + struct.pack("<i", -4) + raw[at + 8 :], (4, 1))
    # A byte size too small for the count it follows.
    two_bodies = n.FrameOfData(frame_number=1, rigid_bodies=sample_frame((4, 1)).rigid_bodies).encode((4, 1))
    at = two_bodies.index(struct.pack("<ii", 2, 2 * n.RigidBody.SIZE))
    short = two_bodies[: at + 4] + struct.pack("<i", 40) + two_bodies[at + 8 :]
    with pytest.raises(n.ProtocolError, match=r"2 rigid body of 38 or more bytes each do not fit their byte size 40"):
        n.FrameOfData.decode(short, (4, 1))

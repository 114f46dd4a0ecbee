"""NatNet (OptiTrack Motive) packets, version-gated, decoded and encoded by the same code.

Each packet is a frozen dataclass with ``decode(payload, version)`` and
``encode(version)``. Which fields exist in which NatNet version is data
(``SINCE``), not ``if`` statements scattered through a parser. Supported and
tested: NatNet 3.0 (byte for byte against datagrams captured from Motive
2.1, ``tests/data/natnet-motive2.1``), 3.1, 4.0 and 4.1 (per-dataset byte
sizes, the asset section, the precision timestamp). NatNet 2.x frames (per-body
marker arrays) are not decoded: a 2.x server is refused with a clear error.

Coordinates are Motive's (metres, right-handed, Y up by default); mapping
onto the lab's floor plane happens in the reader.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field
from enum import IntEnum

Version = tuple[int, int]
SUPPORTED = ((3, 0), (3, 1), (4, 0), (4, 1))

#: The NatNet version in which each optional part of a packet first appears.
SINCE: dict[str, Version] = {
    "rigid_body_marker_positions": (3, 0),  # model definitions: marker offsets and labels
    "rigid_body_marker_names": (4, 0),
    "dataset_sizes": (4, 1),  # frames and model definitions: byte size after each count
    "assets": (4, 1),
    "precision_timestamp": (4, 1),
}


def has(version: Version, part: str) -> bool:
    return version >= SINCE[part]


class MessageId(IntEnum):
    CONNECT = 0
    SERVER_INFO = 1
    REQUEST = 2
    RESPONSE = 3
    REQUEST_MODEL_DEF = 4
    MODEL_DEF = 5
    REQUEST_FRAME = 6
    FRAME_OF_DATA = 7
    MESSAGE_STRING = 8
    DISCONNECT = 9
    KEEP_ALIVE = 10
    UNRECOGNIZED_REQUEST = 11
    ECHO_REQUEST = 12
    ECHO_RESPONSE = 13
    DISCOVERY = 14


class ProtocolError(ValueError):
    """A packet that does not parse; names the part and the byte offset."""


class _In:
    """A cursor over a payload that names the offset of whatever is missing.

    Every count and byte size read from the wire is checked against the bytes left before
    anything is read with it, so no datagram can make the decoder loop, allocate or move
    backwards: decoding costs at most a few passes over the datagram."""

    def __init__(self, data: bytes, what: str) -> None:
        self.data = bytes(data)
        self.offset = 0
        self.what = what

    @property
    def left(self) -> int:
        return len(self.data) - self.offset

    def take(self, fmt: str, part: str):
        size = struct.calcsize(fmt)
        if size > self.left:
            raise ProtocolError(
                f"{self.what}: {part} needs {size} bytes at offset {self.offset}, only {self.left} left"
            )
        values = struct.unpack_from(fmt, self.data, self.offset)
        self.offset += size
        return values if len(values) > 1 else values[0]

    def count(self, part: str, item_size: int) -> int:
        """A signed 32-bit count of items of at least ``item_size`` bytes each."""
        at = self.offset
        n = self.take("<i", part)
        if n < 0 or n * item_size > self.left:
            raise ProtocolError(
                f"{self.what}: {part} {n} at offset {at} does not fit the {self.left} bytes left "
                f"({item_size} or more each)"
            )
        return n

    def byte_size(self, part: str) -> int:
        """A signed 32-bit byte size of what follows (NatNet >= 4.1)."""
        at = self.offset
        size = self.take("<i", part)
        if not 0 <= size <= self.left:
            raise ProtocolError(f"{self.what}: {part} {size} at offset {at} is not in [0, {self.left}], the bytes left")
        return size

    def raw(self, size: int, part: str) -> bytes:
        if not 0 <= size <= self.left:
            raise ProtocolError(
                f"{self.what}: {part} needs {size} bytes at offset {self.offset}, only {self.left} left"
            )
        out = self.data[self.offset : self.offset + size]
        self.offset += size
        return out

    def cstring(self, part: str) -> str:
        end = self.data.find(b"\0", self.offset)
        if end < 0:
            raise ProtocolError(f"{self.what}: {part} at offset {self.offset} has no terminating NUL")
        text = self.data[self.offset : end].decode("utf-8", errors="replace")
        self.offset = end + 1
        return text

    def cstrings(self, n: int, part: str) -> tuple[str, ...]:
        """``n`` NUL-terminated strings, split in one pass."""
        if n == 0:
            return ()
        pieces = self.data[self.offset :].split(b"\0", n)
        if len(pieces) <= n:
            raise ProtocolError(
                f"{self.what}: {part} {len(pieces)} of {n} at offset {self.offset} has no terminating NUL"
            )
        self.offset += sum(len(p) for p in pieces[:n]) + n
        return tuple(p.decode("utf-8", errors="replace") for p in pieces[:n])

    def vec3(self, part: str) -> tuple[float, float, float]:
        return self.take("<3f", part)

    def ints(self, n: int, part: str) -> tuple[int, ...]:
        if n == 0:
            return ()
        values = self.take(f"<{n}i", part)
        return values if n > 1 else (values,)

    def floats(self, n: int, part: str) -> tuple[float, ...]:
        if n == 0:
            return ()
        values = self.take(f"<{n}f", part)
        return values if n > 1 else (values,)

    def vec3s(self, n: int, part: str) -> tuple[tuple[float, float, float], ...]:
        """``n`` consecutive float32 triples (the count already checked)."""
        if n == 0:
            return ()
        flat = self.take(f"<{3 * n}f", part)
        return tuple(zip(flat[0::3], flat[1::3], flat[2::3], strict=True))

    def counted(self, version: Version, part: str, item_size: int) -> int:
        """A count of items, then (NatNet >= 4.1) the byte size of them all, both checked."""
        n = self.count(f"{part} count", item_size)
        if has(version, "dataset_sizes"):
            size = self.byte_size(f"{part} byte size")
            if n * item_size > size:
                raise ProtocolError(
                    f"{self.what}: {n} {part} of {item_size} or more bytes each do not fit their byte size {size} "
                    f"(offset {self.offset - 4})"
                )
        return n

    def done(self) -> None:
        if self.offset != len(self.data):
            raise ProtocolError(f"{self.what}: {self.left} bytes left over at offset {self.offset}")


def _cstring(text: str) -> bytes:
    return text.encode("utf-8") + b"\0"


def _sized(version: Version, count: int, body: bytes) -> bytes:
    """A count, then (NatNet >= 4.1) the byte size of what follows, then the body."""
    out = struct.pack("<i", count)
    if has(version, "dataset_sizes"):
        out += struct.pack("<i", len(body))
    return out + body


def packet(message: MessageId, payload: bytes) -> bytes:
    """A datagram: u16 message id, u16 payload size, payload."""
    return struct.pack("<HH", int(message), len(payload)) + payload


def split_packet(datagram: bytes) -> tuple[MessageId | int, bytes]:
    if len(datagram) < 4:
        raise ProtocolError(f"datagram of {len(datagram)} bytes is shorter than the 4-byte header")
    message, size = struct.unpack_from("<HH", datagram)
    if len(datagram) - 4 != size:
        raise ProtocolError(f"datagram header says {size} payload bytes, {len(datagram) - 4} arrived")
    known = message in MessageId._value2member_map_
    return (MessageId(message) if known else message), datagram[4:]


# ----- connection -------------------------------------------------------------------------
@dataclass(frozen=True)
class Sender:
    """Application name (a 256-byte NUL-padded field, kept raw so packets re-encode exactly),
    application version and NatNet version (4 bytes each)."""

    name_field: bytes
    app_version: tuple[int, int, int, int]
    natnet_version: tuple[int, int, int, int]

    SIZE = 264

    @classmethod
    def make(cls, name: str, app_version, natnet_version) -> Sender:
        raw = name.encode("utf-8")[:255]
        return cls(raw + b"\0" * (256 - len(raw)), tuple(app_version), tuple(natnet_version))

    @property
    def name(self) -> str:
        return self.name_field.split(b"\0", 1)[0].decode("utf-8", errors="replace")

    @property
    def version(self) -> Version:
        return (self.natnet_version[0], self.natnet_version[1])

    @classmethod
    def read(cls, cur: _In) -> Sender:
        name = cur.raw(256, "application name")
        return cls(name, cur.take("<4B", "application version"), cur.take("<4B", "NatNet version"))

    def encode(self) -> bytes:
        return self.name_field + struct.pack("<4B", *self.app_version) + struct.pack("<4B", *self.natnet_version)


@dataclass(frozen=True)
class Connect:
    """CONNECT (client -> server), also the layout of DISCOVERY."""

    sender: Sender

    @classmethod
    def decode(cls, payload: bytes) -> Connect:
        cur = _In(payload, "connect")
        out = cls(Sender.read(cur))
        cur.done()
        return out

    def encode(self) -> bytes:
        return self.sender.encode()


@dataclass(frozen=True)
class ServerInfo:
    sender: Sender
    clock_frequency_hz: int
    data_port: int
    multicast: bool
    multicast_address: str

    @classmethod
    def decode(cls, payload: bytes) -> ServerInfo:
        cur = _In(payload, "server info")
        sender = Sender.read(cur)
        frequency = cur.take("<Q", "clock frequency")
        port = cur.take("<H", "data port")
        multicast = bool(cur.take("<B", "multicast flag"))
        address = ".".join(str(b) for b in cur.take("<4B", "multicast address"))
        cur.done()
        return cls(sender, frequency, port, multicast, address)

    def encode(self) -> bytes:
        address = bytes(int(x) for x in self.multicast_address.split("."))
        return (
            self.sender.encode()
            + struct.pack("<QHB", self.clock_frequency_hz, self.data_port, int(self.multicast))
            + address
        )


@dataclass(frozen=True)
class EchoRequest:
    client_timestamp: int

    @classmethod
    def decode(cls, payload: bytes) -> EchoRequest:
        cur = _In(payload, "echo request")
        out = cls(cur.take("<Q", "timestamp"))
        cur.done()
        return out

    def encode(self) -> bytes:
        return struct.pack("<Q", self.client_timestamp)


@dataclass(frozen=True)
class EchoResponse:
    request_timestamp: int
    received_timestamp: int

    @classmethod
    def decode(cls, payload: bytes) -> EchoResponse:
        cur = _In(payload, "echo response")
        out = cls(*cur.take("<QQ", "timestamps"))
        cur.done()
        return out

    def encode(self) -> bytes:
        return struct.pack("<QQ", self.request_timestamp, self.received_timestamp)


# ----- model definitions ------------------------------------------------------------------
class DatasetType(IntEnum):
    MARKER_SET = 0
    RIGID_BODY = 1
    SKELETON = 2
    FORCE_PLATE = 3
    DEVICE = 4
    CAMERA = 5
    ASSET = 6


@dataclass(frozen=True)
class MarkerSetDescription:
    name: str
    marker_names: tuple[str, ...]

    @classmethod
    def read(cls, cur: _In, version: Version) -> MarkerSetDescription:
        name = cur.cstring("marker set name")
        count = cur.count("marker count", 1)
        return cls(name, cur.cstrings(count, "marker name"))

    def encode(self, version: Version) -> bytes:
        return (
            _cstring(self.name) + struct.pack("<i", len(self.marker_names)) + b"".join(map(_cstring, self.marker_names))
        )


@dataclass(frozen=True)
class RigidBodyDescription:
    name: str
    body_id: int
    parent_id: int
    offset: tuple[float, float, float]
    marker_positions: tuple[tuple[float, float, float], ...] = ()
    marker_labels: tuple[int, ...] = ()
    marker_names: tuple[str, ...] = ()

    @staticmethod
    def min_size(version: Version) -> int:
        """Bytes of the smallest description: empty name, ids, offset (and marker count)."""
        return 1 + 8 + 12 + (4 if has(version, "rigid_body_marker_positions") else 0)

    @classmethod
    def read(cls, cur: _In, version: Version) -> RigidBodyDescription:
        name = cur.cstring("rigid body name")
        body_id, parent = cur.take("<ii", "rigid body id and parent")
        offset = cur.vec3("rigid body offset")
        positions: tuple = ()
        labels: tuple = ()
        names: tuple = ()
        if has(version, "rigid_body_marker_positions"):
            per_marker = 12 + 4 + (1 if has(version, "rigid_body_marker_names") else 0)
            count = cur.count("rigid body marker count", per_marker)
            positions = cur.vec3s(count, "marker positions")
            labels = cur.ints(count, "marker labels")
            if has(version, "rigid_body_marker_names"):
                names = cur.cstrings(count, "marker name")
        return cls(name, body_id, parent, offset, positions, labels, names)

    def encode(self, version: Version) -> bytes:
        out = _cstring(self.name) + struct.pack("<ii3f", self.body_id, self.parent_id, *self.offset)
        if has(version, "rigid_body_marker_positions"):
            out += struct.pack("<i", len(self.marker_positions))
            out += b"".join(struct.pack("<3f", *p) for p in self.marker_positions)
            out += b"".join(struct.pack("<i", label) for label in self.marker_labels)
            if has(version, "rigid_body_marker_names"):
                names = self.marker_names or tuple(f"Marker{k + 1}" for k in range(len(self.marker_positions)))
                out += b"".join(map(_cstring, names))
        return out


@dataclass(frozen=True)
class SkeletonDescription:
    name: str
    skeleton_id: int
    bodies: tuple[RigidBodyDescription, ...]

    @classmethod
    def read(cls, cur: _In, version: Version) -> SkeletonDescription:
        name = cur.cstring("skeleton name")
        skeleton_id = cur.take("<i", "skeleton id")
        count = cur.count("skeleton body count", RigidBodyDescription.min_size(version))
        return cls(name, skeleton_id, tuple(RigidBodyDescription.read(cur, version) for _ in range(count)))

    def encode(self, version: Version) -> bytes:
        return (
            _cstring(self.name)
            + struct.pack("<ii", self.skeleton_id, len(self.bodies))
            + b"".join(b.encode(version) for b in self.bodies)
        )


_DESCRIPTIONS = {
    DatasetType.MARKER_SET: MarkerSetDescription,
    DatasetType.RIGID_BODY: RigidBodyDescription,
    DatasetType.SKELETON: SkeletonDescription,
}


@dataclass(frozen=True)
class ModelDefinitions:
    """The datasets Motive describes. Before NatNet 4.1 a dataset of a type not decoded here
    (force plate, device, camera) cannot be skipped and is an error; from 4.1 on it is skipped
    by its byte size and counted in ``skipped``."""

    datasets: tuple[MarkerSetDescription | RigidBodyDescription | SkeletonDescription, ...]
    skipped: int = 0

    @classmethod
    def decode(cls, payload: bytes, version: Version) -> ModelDefinitions:
        cur = _In(payload, "model definitions")
        count = cur.count("dataset count", 8 if has(version, "dataset_sizes") else 4)
        datasets, skipped = [], 0
        for k in range(count):
            kind = cur.take("<i", f"type of dataset {k}")
            size = cur.byte_size(f"byte size of dataset {k}") if has(version, "dataset_sizes") else None
            reader = _DESCRIPTIONS.get(kind)
            if reader is None:
                if size is None:
                    raise ProtocolError(
                        f"model definitions: dataset {k} has type {kind}, not decoded before NatNet 4.1"
                    )
                cur.raw(size, f"dataset {k} of type {kind}")
                skipped += 1
                continue
            datasets.append(reader.read(cur, version))
        cur.done()
        return cls(tuple(datasets), skipped)

    def encode(self, version: Version) -> bytes:
        out = struct.pack("<i", len(self.datasets))
        kinds = {MarkerSetDescription: 0, RigidBodyDescription: 1, SkeletonDescription: 2}
        for d in self.datasets:
            body = d.encode(version)
            out += struct.pack("<i", kinds[type(d)])
            if has(version, "dataset_sizes"):
                out += struct.pack("<i", len(body))
            out += body
        return out

    def rigid_bodies(self) -> dict[str, RigidBodyDescription]:
        return {d.name: d for d in self.datasets if isinstance(d, RigidBodyDescription)}


# ----- frames of data ---------------------------------------------------------------------
@dataclass(frozen=True)
class RigidBody:
    body_id: int
    position: tuple[float, float, float]
    orientation: tuple[float, float, float, float]  # qx, qy, qz, qw
    mean_error: float
    params: int

    @property
    def tracking_valid(self) -> bool:
        return bool(self.params & 0x01)

    SIZE = 38

    @classmethod
    def read(cls, cur: _In) -> RigidBody:
        body_id, x, y, z, qx, qy, qz, qw, mean_error, params = cur.take("<i3f4ffh", "rigid body")
        return cls(body_id, (x, y, z), (qx, qy, qz, qw), mean_error, params)

    def encode(self) -> bytes:
        return struct.pack("<i3f4ffh", self.body_id, *self.position, *self.orientation, self.mean_error, self.params)


@dataclass(frozen=True)
class LabeledMarker:
    marker_id: int  # model id << 16 | marker id
    position: tuple[float, float, float]
    size: float
    params: int
    residual: float

    @property
    def model_id(self) -> int:
        return self.marker_id >> 16

    @property
    def marker_index(self) -> int:
        return self.marker_id & 0xFFFF

    @property
    def occluded(self) -> bool:
        return bool(self.params & 0x01)

    SIZE = 26

    @classmethod
    def read(cls, cur: _In) -> LabeledMarker:
        marker_id, x, y, z, size, params, residual = cur.take("<i3ffhf", "labeled marker")
        return cls(marker_id, (x, y, z), size, params, residual)

    def encode(self) -> bytes:
        return struct.pack("<i3ffhf", self.marker_id, *self.position, self.size, self.params, self.residual)


@dataclass(frozen=True)
class AnalogDevice:
    """A force plate or device: its id and, per channel, the samples of this frame."""

    device_id: int
    channels: tuple[tuple[float, ...], ...]

    @classmethod
    def read(cls, cur: _In) -> AnalogDevice:
        device_id = cur.take("<i", "device id")
        channels = []
        for _ in range(cur.count("device channel count", 4)):
            channels.append(cur.floats(cur.count("channel sample count", 4), "channel samples"))
        return cls(device_id, tuple(channels))

    def encode(self) -> bytes:
        out = struct.pack("<ii", self.device_id, len(self.channels))
        for samples in self.channels:
            out += struct.pack("<i", len(samples)) + b"".join(struct.pack("<f", s) for s in samples)
        return out


@dataclass(frozen=True)
class FrameOfData:
    """FRAME_OF_DATA of NatNet 3.0-4.1. Timestamps: ``timestamp_s`` (double, seconds since
    Motive started) and three ticks of the server's high-resolution clock."""

    frame_number: int
    marker_sets: tuple[tuple[str, tuple[tuple[float, float, float], ...]], ...] = ()
    unlabeled_markers: tuple[tuple[float, float, float], ...] = ()
    rigid_bodies: tuple[RigidBody, ...] = ()
    skeletons: tuple[tuple[int, tuple[RigidBody, ...]], ...] = ()
    labeled_markers: tuple[LabeledMarker, ...] = ()
    force_plates: tuple[AnalogDevice, ...] = ()
    devices: tuple[AnalogDevice, ...] = ()
    timecode: int = 0
    timecode_subframe: int = 0
    timestamp_s: float = 0.0
    camera_mid_exposure_ticks: int = 0
    data_received_ticks: int = 0
    transmit_ticks: int = 0
    precision_timestamp: tuple[int, int] = (0, 0)  # seconds, fraction (NatNet >= 4.1)
    params: int = 0
    assets_raw: bytes = field(default=b"", repr=False)  # 4.1 asset section, kept undecoded
    asset_count: int = 0

    @classmethod
    def decode(cls, payload: bytes, version: Version) -> FrameOfData:
        if version not in SUPPORTED:
            raise ProtocolError(f"frame of data: NatNet {version[0]}.{version[1]} is not supported ({SUPPORTED})")
        cur = _In(payload, f"NatNet {version[0]}.{version[1]} frame")
        frame_number = cur.take("<i", "frame number")

        marker_sets = []
        for _ in range(cur.counted(version, "marker set", 1 + 4)):
            name = cur.cstring("marker set name")
            marker_sets.append((name, cur.vec3s(cur.count("marker count", 12), "markers")))

        unlabeled = cur.vec3s(cur.counted(version, "unlabeled marker", 12), "unlabeled markers")
        bodies = tuple(RigidBody.read(cur) for _ in range(cur.counted(version, "rigid body", RigidBody.SIZE)))

        skeletons = []
        for _ in range(cur.counted(version, "skeleton", 8)):
            skeleton_id = cur.take("<i", "skeleton id")
            n = cur.count("skeleton body count", RigidBody.SIZE)
            skeletons.append((skeleton_id, tuple(RigidBody.read(cur) for _ in range(n))))

        asset_count, assets_raw = 0, b""
        if has(version, "assets"):
            asset_count = cur.count("asset count", 0)
            assets_raw = cur.raw(cur.byte_size("assets byte size"), "assets")

        labeled = tuple(
            LabeledMarker.read(cur) for _ in range(cur.counted(version, "labeled marker", LabeledMarker.SIZE))
        )
        plates = tuple(AnalogDevice.read(cur) for _ in range(cur.counted(version, "force plate", 8)))
        devices = tuple(AnalogDevice.read(cur) for _ in range(cur.counted(version, "device", 8)))

        timecode, subframe = cur.take("<II", "timecode")
        timestamp = cur.take("<d", "timestamp")
        mid, received, transmit = cur.take("<QQQ", "high-resolution timestamps")
        precision = (0, 0)
        if has(version, "precision_timestamp"):
            precision = cur.take("<II", "precision timestamp")
        params = cur.take("<h", "frame params")
        # Motive appends a 4-byte end-of-data tag; accept a frame with or without it.
        if len(cur.data) - cur.offset == 4:
            cur.take("<i", "end of data tag")
        cur.done()
        return cls(
            frame_number, tuple(marker_sets), unlabeled, bodies, tuple(skeletons), labeled, plates, devices,
            timecode, subframe, timestamp, mid, received, transmit, precision, params, assets_raw, asset_count,
        )  # fmt: skip

    def encode(self, version: Version, end_tag: bool = True) -> bytes:
        out = struct.pack("<i", self.frame_number)
        body = b"".join(
            _cstring(name) + struct.pack("<i", len(ms)) + b"".join(struct.pack("<3f", *m) for m in ms)
            for name, ms in self.marker_sets
        )
        out += _sized(version, len(self.marker_sets), body)
        out += _sized(
            version, len(self.unlabeled_markers), b"".join(struct.pack("<3f", *m) for m in self.unlabeled_markers)
        )
        out += _sized(version, len(self.rigid_bodies), b"".join(b.encode() for b in self.rigid_bodies))
        body = b"".join(
            struct.pack("<ii", sid, len(bs)) + b"".join(b.encode() for b in bs) for sid, bs in self.skeletons
        )
        out += _sized(version, len(self.skeletons), body)
        if has(version, "assets"):
            out += struct.pack("<ii", self.asset_count, len(self.assets_raw)) + self.assets_raw
        out += _sized(version, len(self.labeled_markers), b"".join(m.encode() for m in self.labeled_markers))
        out += _sized(version, len(self.force_plates), b"".join(d.encode() for d in self.force_plates))
        out += _sized(version, len(self.devices), b"".join(d.encode() for d in self.devices))
        out += struct.pack("<IId", self.timecode, self.timecode_subframe, self.timestamp_s)
        out += struct.pack("<QQQ", self.camera_mid_exposure_ticks, self.data_received_ticks, self.transmit_ticks)
        if has(version, "precision_timestamp"):
            out += struct.pack("<II", *self.precision_timestamp)
        out += struct.pack("<h", self.params)
        if end_tag:
            out += struct.pack("<i", 0)
        return out

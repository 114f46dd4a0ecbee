"""The RPLidar A1 binary serial protocol: requests, response descriptors and payloads.

Each wire structure is a frozen dataclass with ``decode`` (bytes -> value) and
``encode`` (value -> bytes), so the emulator (encoder) and the reader
(decoder) mirror each other and are tested as a round trip and against bytes
captured from real devices. Layouts follow Slamtec's protocol document and
SDK: all multi-byte fields little-endian, angles in the device's clockwise
degrees (q6: 1/64 deg; q14 "angle_z": 90/16384 deg), distances in mm (q2: 1/4 mm).
Units are converted to SI and counter-clockwise only by the reader.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from enum import IntEnum

SYNC_REQUEST = 0xA5
SYNC_RESPONSE = (0xA5, 0x5A)
BAUD_RATE = 115200
#: A full turn in the q6 angle unit; a device angle is in [0, FULL_TURN_Q6).
FULL_TURN_Q6 = 360 * 64


class Command(IntEnum):
    STOP = 0x25
    RESET = 0x40
    SCAN = 0x20
    EXPRESS_SCAN = 0x82
    FORCE_SCAN = 0x21
    GET_INFO = 0x50
    GET_HEALTH = 0x52
    GET_SAMPLERATE = 0x59
    GET_LIDAR_CONF = 0x84
    SET_MOTOR_PWM = 0xF0


class DataType(IntEnum):
    """The data type byte of a response descriptor."""

    DEVICE_INFO = 0x04
    DEVICE_HEALTH = 0x06
    SAMPLE_RATE = 0x15
    LIDAR_CONF = 0x20
    MEASUREMENT = 0x81
    MEASUREMENT_CAPSULED = 0x82
    MEASUREMENT_CAPSULED_ULTRA = 0x84  # Boost and Sensitivity modes of an A1 on firmware 1.29


class SendMode(IntEnum):
    SINGLE = 0
    MULTIPLE = 1


class HealthStatus(IntEnum):
    GOOD = 0
    WARNING = 1
    ERROR = 2


class ProtocolError(ValueError):
    """Bytes that do not form the structure expected; says which and where. The decoders
    raise nothing else, whatever the bytes."""


def _need(raw: bytes | bytearray, offset: int, size: int, what: str) -> None:
    if offset < 0 or len(raw) - offset < size:
        raise ProtocolError(f"{what}: expected {size} bytes at offset {offset}, got {max(len(raw) - offset, 0)}")


def encode_request(command: Command, payload: bytes = b"") -> bytes:
    """A request packet: A5 cmd [size payload checksum]; the checksum XORs every byte before it."""
    packet = bytes((SYNC_REQUEST, int(command)))
    if payload or command & 0x80:
        packet += bytes((len(payload),)) + payload
        checksum = 0
        for b in packet:
            checksum ^= b
        packet += bytes((checksum,))
    return packet


def express_scan_request() -> bytes:
    """EXPRESS_SCAN in the legacy (capsuled) working mode, as the A1 firmware answers it."""
    return encode_request(Command.EXPRESS_SCAN, b"\x00\x00\x00\x00\x00")


@dataclass(frozen=True)
class ResponseDescriptor:
    """A5 5A, then 30 bits of length and 2 bits of send mode (u32 LE), then the data type."""

    length: int
    send_mode: SendMode
    data_type: int

    SIZE = 7

    @classmethod
    def decode(cls, raw: bytes) -> ResponseDescriptor:
        if len(raw) != cls.SIZE:
            raise ProtocolError(f"response descriptor: expected {cls.SIZE} bytes, got {len(raw)}")
        if (raw[0], raw[1]) != SYNC_RESPONSE:
            raise ProtocolError(f"response descriptor: expected sync A5 5A, got {raw[:2].hex(' ').upper()}")
        word = struct.unpack_from("<I", raw, 2)[0]
        if word >> 30 not in (SendMode.SINGLE, SendMode.MULTIPLE):
            raise ProtocolError(f"response descriptor: send mode {word >> 30} at byte 5 (bits 6-7), expected 0 or 1")
        return cls(word & 0x3FFFFFFF, SendMode(word >> 30), raw[6])

    def encode(self) -> bytes:
        word = (self.length & 0x3FFFFFFF) | (int(self.send_mode) << 30)
        return bytes(SYNC_RESPONSE) + struct.pack("<I", word) + bytes((self.data_type,))


class ConfType(IntEnum):
    """GET_LIDAR_CONF entries (firmware 1.24 on) that Slamtec's SDK 2.x asks an A1 for."""

    DESIRED_ROT_FREQ = 0x01
    SCAN_MODE_COUNT = 0x70
    SCAN_MODE_US_PER_SAMPLE = 0x71
    SCAN_MODE_MAX_DISTANCE = 0x74
    SCAN_MODE_ANS_TYPE = 0x75
    SCAN_MODE_TYPICAL = 0x7C
    SCAN_MODE_NAME = 0x7F


#: Entries whose request carries the scan mode id (u16) after the type.
PER_MODE_CONF = frozenset(
    {ConfType.SCAN_MODE_US_PER_SAMPLE, ConfType.SCAN_MODE_MAX_DISTANCE, ConfType.SCAN_MODE_ANS_TYPE,
     ConfType.SCAN_MODE_NAME}
)  # fmt: skip


@dataclass(frozen=True)
class LidarConf:
    """A GET_LIDAR_CONF request payload or answer: the entry type (u32 LE), then its bytes
    (in a request: the scan mode id u16 for per-mode entries; in an answer: the value)."""

    conf_type: int
    data: bytes = b""

    @classmethod
    def decode(cls, raw: bytes) -> LidarConf:
        _need(raw, 0, 4, "lidar conf")
        return cls(struct.unpack_from("<I", raw)[0], bytes(raw[4:]))

    def encode(self) -> bytes:
        return struct.pack("<I", self.conf_type) + self.data

    @property
    def mode_id(self) -> int:
        """The scan mode id a per-mode request asks about."""
        _need(self.data, 0, 2, f"lidar conf {self.conf_type:#x} request: scan mode id")
        return struct.unpack_from("<H", self.data)[0]


@dataclass(frozen=True)
class ScanMode:
    """One scan mode as GET_LIDAR_CONF describes it (ids are the SDK's: 0 standard, 1 express)."""

    mode_id: int
    name: str
    us_per_sample: float
    max_distance_m: float
    answer_type: int

    def conf(self, conf_type: ConfType) -> bytes:
        """The answer value for a per-mode entry, in the SDK's encodings (q8 u32, u8, C string)."""
        if conf_type == ConfType.SCAN_MODE_US_PER_SAMPLE:
            return struct.pack("<I", round(self.us_per_sample * 256))
        if conf_type == ConfType.SCAN_MODE_MAX_DISTANCE:
            return struct.pack("<I", round(self.max_distance_m * 256))
        if conf_type == ConfType.SCAN_MODE_ANS_TYPE:
            return bytes((self.answer_type,))
        if conf_type == ConfType.SCAN_MODE_NAME:
            return self.name.encode("ascii") + b"\0"
        raise ValueError(f"{conf_type!r} is not a per-mode entry")


DESCRIPTORS = {
    Command.GET_INFO: ResponseDescriptor(20, SendMode.SINGLE, DataType.DEVICE_INFO),
    Command.GET_HEALTH: ResponseDescriptor(3, SendMode.SINGLE, DataType.DEVICE_HEALTH),
    Command.GET_SAMPLERATE: ResponseDescriptor(4, SendMode.SINGLE, DataType.SAMPLE_RATE),
    Command.SCAN: ResponseDescriptor(5, SendMode.MULTIPLE, DataType.MEASUREMENT),
    Command.FORCE_SCAN: ResponseDescriptor(5, SendMode.MULTIPLE, DataType.MEASUREMENT),
    Command.EXPRESS_SCAN: ResponseDescriptor(84, SendMode.MULTIPLE, DataType.MEASUREMENT_CAPSULED),
}


def conf_descriptor(answer_size: int) -> ResponseDescriptor:
    """GET_LIDAR_CONF answers are variable in length: type (4 bytes) and value."""
    return ResponseDescriptor(answer_size, SendMode.SINGLE, DataType.LIDAR_CONF)


@dataclass(frozen=True)
class DeviceInfo:
    model: int
    firmware_minor: int
    firmware_major: int
    hardware: int
    serial_number: bytes  # 16 bytes; lidars are told apart by it

    SIZE = 20

    @classmethod
    def decode(cls, raw: bytes) -> DeviceInfo:
        if len(raw) != cls.SIZE:
            raise ProtocolError(f"device info: expected {cls.SIZE} bytes, got {len(raw)}")
        return cls(raw[0], raw[1], raw[2], raw[3], bytes(raw[4:20]))

    def encode(self) -> bytes:
        if len(self.serial_number) != 16:
            raise ValueError(f"DeviceInfo.serial_number must be 16 bytes, got {len(self.serial_number)}")
        return bytes((self.model, self.firmware_minor, self.firmware_major, self.hardware)) + self.serial_number

    @property
    def serial_hex(self) -> str:
        """The serial as Slamtec's tools print it: 32 upper-case hex digits."""
        return self.serial_number.hex().upper()

    @property
    def firmware(self) -> str:
        return f"{self.firmware_major}.{self.firmware_minor:02d}"


@dataclass(frozen=True)
class DeviceHealth:
    """Status byte and error code (u16 little-endian, as Slamtec's SDK reads it)."""

    status: HealthStatus
    error_code: int

    SIZE = 3

    @classmethod
    def decode(cls, raw: bytes) -> DeviceHealth:
        if len(raw) != cls.SIZE:
            raise ProtocolError(f"device health: expected {cls.SIZE} bytes, got {len(raw)}")
        if raw[0] not in (HealthStatus.GOOD, HealthStatus.WARNING, HealthStatus.ERROR):
            raise ProtocolError(f"device health: status {raw[0]} at byte 0, expected 0, 1 or 2")
        return cls(HealthStatus(raw[0]), struct.unpack_from("<H", raw, 1)[0])

    def encode(self) -> bytes:
        return bytes((int(self.status),)) + struct.pack("<H", self.error_code)


@dataclass(frozen=True)
class SampleRate:
    """Time per sample in microseconds, standard and express scans."""

    standard_us: int
    express_us: int

    SIZE = 4

    @classmethod
    def decode(cls, raw: bytes) -> SampleRate:
        if len(raw) != cls.SIZE:
            raise ProtocolError(f"sample rate: expected {cls.SIZE} bytes, got {len(raw)}")
        return cls(*struct.unpack("<HH", raw))

    def encode(self) -> bytes:
        return struct.pack("<HH", self.standard_us, self.express_us)


@dataclass(frozen=True)
class ScanNode:
    """One measurement: start-of-revolution flag, quality (0-63), angle q6 (1/64 deg,
    clockwise), distance q2 (1/4 mm; 0 = invalid)."""

    start: bool
    quality: int
    angle_q6: int
    distance_q2: int

    SIZE = 5

    @property
    def angle_deg(self) -> float:
        return self.angle_q6 / 64.0

    @property
    def distance_mm(self) -> float:
        return self.distance_q2 / 4.0

    @classmethod
    def is_valid_frame(cls, raw: bytes | bytearray, offset: int = 0) -> bool:
        """The protocol's own consistency checks: S and not-S differ, check bit C is 1 (False
        when fewer than 5 bytes are left)."""
        if offset < 0 or len(raw) - offset < cls.SIZE:
            return False
        b0, b1 = raw[offset], raw[offset + 1]
        return ((b0 & 1) != ((b0 >> 1) & 1)) and (b1 & 1) == 1

    @classmethod
    def decode(cls, raw: bytes | bytearray, offset: int = 0) -> ScanNode:
        _need(raw, offset, cls.SIZE, "scan node")
        if not cls.is_valid_frame(raw, offset):
            raise ProtocolError(f"scan node at offset {offset}: start/inverse-start or check bit wrong")
        b0, b1, b2, d0, d1 = raw[offset : offset + 5]
        return cls(bool(b0 & 1), b0 >> 2, (b1 >> 1) | (b2 << 7), d0 | (d1 << 8))

    def encode(self) -> bytes:
        b0 = (self.quality << 2) | (0b01 if self.start else 0b10)
        b1 = ((self.angle_q6 & 0x7F) << 1) | 1
        b2 = (self.angle_q6 >> 7) & 0xFF
        return bytes((b0 & 0xFF, b1, b2)) + struct.pack("<H", self.distance_q2)


@dataclass(frozen=True)
class Cabin:
    """Two measurements of an express capsule: distances q2 (low two bits hold the high bits
    of the angle offsets) and the low nibbles of the two angle offsets (q3, 1/8 deg)."""

    distance_angle_1: int
    distance_angle_2: int
    offset_angles_q3: int


def _capsule_frame_ok(raw: bytes | bytearray, offset: int, size: int) -> bool:
    """A capsule of ``size`` bytes at ``offset`` with its sync nibbles (0xA, 0x5) and the XOR
    checksum of its payload right (express, dense and ultra capsules alike)."""
    if offset < 0 or len(raw) - offset < size:
        return False
    b0, b1 = raw[offset], raw[offset + 1]
    if (b0 >> 4) != 0xA or (b1 >> 4) != 0x5:
        return False
    expected = (b0 & 0xF) | ((b1 & 0xF) << 4)
    return ExpressCapsule.checksum_of(raw[offset + 2 : offset + size]) == expected


@dataclass(frozen=True)
class ExpressCapsule:
    """An 84-byte capsule of the legacy express scan: sync nibbles 0xA, 0x5, a 4+4-bit
    checksum (XOR of bytes 2..83), the start angle q6 with the new-scan flag in bit 15,
    and 16 cabins of 2 measurements."""

    start_angle_q6: int
    new_scan: bool
    cabins: tuple[Cabin, ...]

    SIZE = 84

    @staticmethod
    def checksum_of(body: bytes | bytearray) -> int:
        c = 0
        for b in body:
            c ^= b
        return c

    @classmethod
    def is_valid_frame(cls, raw: bytes | bytearray, offset: int = 0) -> bool:
        """Sync nibbles and checksum right (the start angle is range-checked by ``decode``)."""
        return _capsule_frame_ok(raw, offset, cls.SIZE)

    @classmethod
    def decode(cls, raw: bytes | bytearray, offset: int = 0) -> ExpressCapsule:
        _need(raw, offset, cls.SIZE, "express capsule")
        b0, b1 = raw[offset], raw[offset + 1]
        if (b0 >> 4) != 0xA or (b1 >> 4) != 0x5:
            raise ProtocolError(
                f"express capsule at offset {offset}: sync nibbles {b0 >> 4:X}, {b1 >> 4:X}, expected A, 5"
            )
        if not cls.is_valid_frame(raw, offset):
            raise ProtocolError(f"express capsule at offset {offset}: checksum mismatch")
        word = struct.unpack_from("<H", raw, offset + 2)[0]
        if word & 0x7FFF >= FULL_TURN_Q6:
            raise ProtocolError(
                f"express capsule at offset {offset}: start angle {(word & 0x7FFF) / 64:.3f} deg "
                f"(bytes {offset + 2}-{offset + 3}), expected below 360"
            )
        cabins = tuple(Cabin(*struct.unpack_from("<HHB", raw, offset + 4 + 5 * k)) for k in range(16))
        return cls(word & 0x7FFF, bool(word & 0x8000), cabins)

    def encode(self) -> bytes:
        body = struct.pack("<H", (self.start_angle_q6 & 0x7FFF) | (0x8000 if self.new_scan else 0))
        for c in self.cabins:
            body += struct.pack("<HHB", c.distance_angle_1, c.distance_angle_2, c.offset_angles_q3)
        checksum = self.checksum_of(body)
        return bytes((0xA0 | (checksum & 0xF), 0x50 | (checksum >> 4))) + body


@dataclass(frozen=True)
class ExpressNode:
    """A measurement decoded from two consecutive capsules, in the SDK's units: angle_z_q14
    (90/16384 deg, clockwise), distance q2 (1/4 mm)."""

    start: bool
    quality: int
    angle_z_q14: int
    distance_q2: int

    @property
    def angle_deg(self) -> float:
        return self.angle_z_q14 * 90.0 / 16384.0

    @property
    def distance_mm(self) -> float:
        return self.distance_q2 / 4.0


def capsule_nodes(previous: ExpressCapsule, current: ExpressCapsule) -> list[ExpressNode]:
    """The 32 measurements of ``previous``: their angles interpolate from its start angle to
    ``current``'s, each corrected by its cabin's angle offset (Slamtec SDK, legacy capsules)."""
    prev_q8 = previous.start_angle_q6 << 2
    cur_q8 = current.start_angle_q6 << 2
    diff_q8 = cur_q8 - prev_q8
    if prev_q8 > cur_q8:
        diff_q8 += 360 << 8
    step_q16 = diff_q8 << 3  # (diff / 32 measurements) in q16
    raw_q16 = prev_q8 << 8
    full_q16 = 360 << 16
    nodes = []
    for cabin in previous.cabins:
        pairs = (
            (cabin.distance_angle_1, (cabin.offset_angles_q3 & 0xF) | ((cabin.distance_angle_1 & 0x3) << 4)),
            (cabin.distance_angle_2, (cabin.offset_angles_q3 >> 4) | ((cabin.distance_angle_2 & 0x3) << 4)),
        )
        for distance_field, offset_q3 in pairs:
            start = (raw_q16 + step_q16) % full_q16 < step_q16
            angle_q6 = (raw_q16 - (offset_q3 << 13)) >> 10
            raw_q16 += step_q16
            if angle_q6 < 0:
                angle_q6 += 360 << 6
            if angle_q6 >= 360 << 6:
                angle_q6 -= 360 << 6
            distance_q2 = distance_field & 0xFFFC
            quality = 0x2F if distance_q2 else 0
            nodes.append(ExpressNode(start, quality, (angle_q6 << 8) // 90, distance_q2))
    return nodes


#: Slamtec's variable bit scale for the 12-bit major distance of an ultra cabin: codes from
#: each base on stand for millimetres from each target on, in steps of 2**level.
_VBS_LEVELS = ((3328, 1 << 14, 4), (1792, 1 << 12, 3), (1280, 1 << 11, 2), (512, 1 << 9, 1), (0, 0, 0))
#: The largest distance (mm) the 12-bit major can stand for.
ULTRA_MAX_MM = (1 << 14) + ((0xFFF - 3328) << 4)
#: A 10-bit predict field with one of these values stands for no return.
_NO_PREDICT = (0x1FF, -0x200)


def varbitscale_decode(code: int) -> tuple[int, int]:
    """(millimetres, scale level) of a 12-bit major distance code."""
    for base, target, level in _VBS_LEVELS:
        if code >= base:
            return target + ((code - base) << level), level
    raise ProtocolError(f"varbitscale code {code} is negative")


def varbitscale_encode(mm: int) -> int:
    """The 12-bit code whose decoding is nearest ``mm`` (0..ULTRA_MAX_MM) from below."""
    if not 0 <= mm <= ULTRA_MAX_MM:
        raise ProtocolError(f"distance {mm} mm is outside 0..{ULTRA_MAX_MM} mm of an ultra capsule")
    for base, target, level in _VBS_LEVELS:
        if mm >= target:
            return base + ((mm - target) >> level)
    raise AssertionError("unreachable: the last level starts at 0")


def _signed10(bits: int) -> int:
    return bits - 0x400 if bits & 0x200 else bits


@dataclass(frozen=True)
class UltraCabin:
    """Three measurements of an ultra capsule in one little-endian u32: a 12-bit major
    distance (varbitscale) and two signed 10-bit predictions, in steps of the scale level of
    this cabin's major (the second) and of the next cabin's (the third)."""

    major: int
    predict1: int
    predict2: int

    def word(self) -> int:
        return (self.major & 0xFFF) | ((self.predict1 & 0x3FF) << 12) | ((self.predict2 & 0x3FF) << 22)

    @classmethod
    def from_word(cls, word: int) -> UltraCabin:
        return cls(word & 0xFFF, _signed10((word >> 12) & 0x3FF), _signed10(word >> 22))


@dataclass(frozen=True)
class UltraCapsule:
    """A 132-byte ultra capsule (answer type 0x84): sync nibbles and checksum as an express
    capsule's, the start angle q6 with the new-scan flag, and 32 cabins of 3 measurements."""

    start_angle_q6: int
    new_scan: bool
    cabins: tuple[UltraCabin, ...]

    SIZE = 132

    @classmethod
    def is_valid_frame(cls, raw: bytes | bytearray, offset: int = 0) -> bool:
        return _capsule_frame_ok(raw, offset, cls.SIZE)

    @classmethod
    def decode(cls, raw: bytes | bytearray, offset: int = 0) -> UltraCapsule:
        _need(raw, offset, cls.SIZE, "ultra capsule")
        if not cls.is_valid_frame(raw, offset):
            raise ProtocolError(f"ultra capsule at offset {offset}: sync nibbles or checksum wrong")
        word = struct.unpack_from("<H", raw, offset + 2)[0]
        if word & 0x7FFF >= FULL_TURN_Q6:
            raise ProtocolError(
                f"ultra capsule at offset {offset}: start angle {(word & 0x7FFF) / 64:.3f} deg "
                f"(bytes {offset + 2}-{offset + 3}), expected below 360"
            )
        words = struct.unpack_from("<32I", raw, offset + 4)
        return cls(word & 0x7FFF, bool(word & 0x8000), tuple(UltraCabin.from_word(w) for w in words))

    def encode(self) -> bytes:
        body = struct.pack("<H", (self.start_angle_q6 & 0x7FFF) | (0x8000 if self.new_scan else 0))
        body += struct.pack("<32I", *(c.word() for c in self.cabins))
        checksum = ExpressCapsule.checksum_of(body)
        return bytes((0xA0 | (checksum & 0xF), 0x50 | (checksum >> 4))) + body


def ultra_distances_mm(previous: UltraCapsule, current: UltraCapsule) -> list[int]:
    """The 96 distances (mm, 0: no return) of ``previous``; its last cabin's third one is
    predicted from ``current``'s first major (Slamtec SDK 2.x, ultra capsules)."""
    majors = [c.major for c in previous.cabins] + [current.cabins[0].major]
    out = []
    for k, cabin in enumerate(previous.cabins):
        major, level = varbitscale_decode(majors[k])
        next_major, next_level = varbitscale_decode(majors[k + 1])
        base1, level1 = (next_major, next_level) if major == 0 and next_major else (major, level)
        out.append(major)
        for predict, base, shift in ((cabin.predict1, base1, level1), (cabin.predict2, next_major, next_level)):
            out.append(0 if predict in _NO_PREDICT else (predict << shift) + base)
    return out


#: Slamtec SDK 2.x: the angle an ultra sample is reported at lies this far (q16 radians)
#: behind the raw angle interpolated between capsule start angles, less a term in 1/distance.
_ULTRA_OFFSET_NEAR_Q16 = int(7.5 * 3.1415926535 * 65536 / 180.0)
_ULTRA_OFFSET_FAR_Q16 = int(8 * 3.1415926535 * 65536 / 180)


def ultra_angle_offset_q16(distance_q2: int) -> int:
    """The angle compensation (q16 degrees) the SDK subtracts from an ultra sample's raw angle."""
    offset_rad_q16 = _ULTRA_OFFSET_NEAR_Q16
    if distance_q2 >= 50 * 4:
        k2 = 98361 // distance_q2
        offset_rad_q16 = _ULTRA_OFFSET_FAR_Q16 - (k2 << 6) - (k2 * k2 * k2) // 98304
    return int(offset_rad_q16 * 180 / 3.14159265)


def ultra_raw_angles_q16(previous: UltraCapsule, current: UltraCapsule) -> list[int]:
    """The 96 raw angles (q16 degrees, before compensation, not wrapped) of ``previous``."""
    prev_q8 = previous.start_angle_q6 << 2
    diff_q8 = (current.start_angle_q6 << 2) - prev_q8
    if diff_q8 < 0:
        diff_q8 += 360 << 8
    step_q16 = (diff_q8 << 3) // 3
    return [(prev_q8 << 8) + k * step_q16 for k in range(96)]


def ultra_angle_q6(raw_q16: int, distance_q2: int) -> int:
    """The reported angle (q6, in [0, 360 deg)) of an ultra sample at ``raw_q16``."""
    angle_q6 = (raw_q16 - ultra_angle_offset_q16(distance_q2)) >> 10
    return angle_q6 % FULL_TURN_Q6


def ultra_capsule_nodes(previous: UltraCapsule, current: UltraCapsule) -> list[ExpressNode]:
    """The 96 measurements of ``previous``, as Slamtec's SDK 2.x decodes two consecutive
    ultra capsules (quality 0x2F where there is a return)."""
    raw = ultra_raw_angles_q16(previous, current)
    step_q16 = raw[1] - raw[0]
    full_q16 = 360 << 16
    nodes = []
    for raw_q16, mm in zip(raw, ultra_distances_mm(previous, current), strict=True):
        distance_q2 = mm << 2
        start = (raw_q16 + step_q16) % full_q16 < step_q16
        angle_q6 = ultra_angle_q6(raw_q16, distance_q2)
        nodes.append(ExpressNode(start, 0x2F if distance_q2 else 0, (angle_q6 << 8) // 90, distance_q2))
    return nodes


def capsule_pair_nodes(previous: bytes, current: bytes) -> list[ExpressNode]:
    """The measurements of the capsule ``previous`` (express or ultra, by its size) as the SDK
    decodes it when ``current`` follows it."""
    if len(previous) == UltraCapsule.SIZE:
        return ultra_capsule_nodes(UltraCapsule.decode(previous), UltraCapsule.decode(current))
    return capsule_nodes(ExpressCapsule.decode(previous), ExpressCapsule.decode(current))


@dataclass(frozen=True)
class Request:
    """A request as the device receives it: command byte and payload (checksum verified)."""

    command: int
    payload: bytes = b""


class RequestParser:
    """The device's side of the request stream: ``A5 cmd`` or ``A5 cmd size payload checksum``
    (commands with bit 7 set carry a payload).

    A request that does not complete within ``timeout_s`` of its first byte, or whose checksum
    is wrong, is given up: its sync byte is dropped and parsing resumes at the next byte, so a
    stray ``A5`` or a cut request costs only its own bytes. Pure: the caller passes the time.
    """

    def __init__(self, timeout_s: float = 0.05) -> None:
        self.timeout_s = timeout_s
        self.bytes_dropped = 0
        self.requests_abandoned = 0
        self._buffer = bytearray()
        self._first_byte_time: float | None = None

    def feed(self, data: bytes, now: float) -> list[Request]:
        self._buffer += data
        requests: list[Request] = []
        buffer = self._buffer
        while buffer:
            if buffer[0] != SYNC_REQUEST:
                del buffer[0]
                self.bytes_dropped += 1
                self._first_byte_time = None
                continue
            if self._first_byte_time is None:
                self._first_byte_time = now
            if len(buffer) > 1 and buffer[1] == SYNC_REQUEST:
                self._abandon()  # a repeated sync byte is no command
                continue
            size = self._size(buffer)
            if size is None or len(buffer) < size:
                if now - self._first_byte_time > self.timeout_s:
                    self._abandon()
                    continue
                break
            packet = bytes(buffer[:size])
            if size > 2 and self._checksum(packet[:-1]) != packet[-1]:
                self._abandon()
                continue
            del buffer[:size]
            self._first_byte_time = None
            requests.append(Request(packet[1], packet[3:-1] if size > 2 else b""))
        return requests

    @staticmethod
    def _size(buffer: bytearray) -> int | None:
        """The request's full length, or None while its length byte has not arrived."""
        if len(buffer) < 2:
            return None
        if not buffer[1] & 0x80:
            return 2
        if len(buffer) < 3:
            return None
        return 4 + buffer[2]

    @staticmethod
    def _checksum(packet: bytes) -> int:
        c = 0
        for b in packet:
            c ^= b
        return c

    def _abandon(self) -> None:
        del self._buffer[0]
        self.bytes_dropped += 1
        self.requests_abandoned += 1
        self._first_byte_time = None

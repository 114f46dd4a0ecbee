"""An RPLidar A1M8 that speaks the real binary protocol on a TCP socket (``socket://`` URL)
or, with ``pty=True``, on a pseudo-terminal that serial-port clients open as a device.

It answers STOP, RESET (with the A1's ASCII banner), GET_INFO, GET_HEALTH,
GET_SAMPLERATE, SCAN, FORCE_SCAN, EXPRESS_SCAN (working mode 0 or the Express
mode id 1: legacy capsules; the Boost and Sensitivity mode ids 2 and 3: ultra
capsules, answer type 0x84) and GET_LIDAR_CONF (firmware 1.24+: desired rotation
speed, scan mode count, typical mode, and per mode its sample duration, maximum
distance, answer type and name, as Slamtec's SDK 2.x reads them before it starts
a scan). The modes are those an A1M8 (hardware 7) on firmware 1.29 lists:
Standard 2 k, Express 4 k, Boost and Sensitivity 7.9 k samples/s, 12 m, the typical
one Sensitivity (sources at ``STANDARD_MODE_ID``). It ignores SET_MOTOR_PWM and
unknown requests as the A1 does. A request cut short is given up after
``REQUEST_TIMEOUT_S`` (``protocol.RequestParser``).
Ranges come from ray casting a ``Scene`` at each sample's time from the lidar's
true pose, with noise drawn inside (``bearing_bound_rad``, ``range_bound_m``),
quantised as the device does. Bytes leave no faster than 115200 baud allows, at
the A1's sample and rotation rates. Faults can be injected while it runs: unplug,
garbage, line noise, stall, truncated packets.

Standalone, for a client that wants a serial device (Slamtec's ``ultra_simple``,
pyrplidar, a terminal)::

    python -m hilloc.devices.rplidar.emulator --pty      # prints the port, e.g. /dev/pts/3

The motor: on a real A1 the USB adapter's DTR line drives it. A TCP socket
carries no DTR (pyserial's socket:// ignores it) and a pty has no modem lines,
so this emulator spins whenever it is asked to scan.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import select
import socket
import struct
import threading
import time
import tty
from collections import deque
from dataclasses import dataclass

import numpy as np

from hilloc.devices.rplidar import protocol as p
from hilloc.simulation import lab
from hilloc.simulation.scans import beam_direction
from hilloc.simulation.scene import Scene
from hilloc.simulation.world import Pose2D

BANNER = b"RP LIDAR System.\r\nFirmware Ver 1.29 - rc1, HW Ver 7\r\nModel: 18\r\n"
BYTES_PER_SECOND = p.BAUD_RATE / 10  # 8N1: ten bits a byte
REQUEST_TIMEOUT_S = 0.05
#: The scan modes of an A1M8 (hardware 7) on firmware 1.29, ids as its GET_LIDAR_CONF
#: numbers them. Sources (public logs of Slamtec's own drivers): ``sllidar_node`` lists
#: "Standard 2.0K, Express 3.9K, Boost 7.9K, Sensitivity 7.9K", 12 m each, for an A1;
#: ``rplidar_ros`` with no scan_mode set (so the typical mode) on "Firmware Ver: 1.29,
#: Hardware Rev: 7" reports "current scan mode: Sensitivity, sample rate: 8 Khz, max_distance:
#: 12.0 m". Older A1s (firmware 1.24, hardware 5) list Standard, Express and Boost only, and
#: one other A1 log adds Stability 5.0K. Answer types are the SDK header's
#: (``SL_LIDAR_ANS_TYPE_MEASUREMENT`` 0x81, ``..._CAPSULED`` 0x82, ``..._CAPSULED_ULTRA`` 0x84).
STANDARD_MODE_ID = 0
EXPRESS_MODE_ID = 1
BOOST_MODE_ID = 2
SENSITIVITY_MODE_ID = 3
#: Boost and Sensitivity: 7.9 k samples/s.
ULTRA_SAMPLE_US = 126.0
ULTRA_DESCRIPTOR = p.ResponseDescriptor(p.UltraCapsule.SIZE, p.SendMode.MULTIPLE, p.DataType.MEASUREMENT_CAPSULED_ULTRA)
#: The raw angle of an ultra capsule leads the reported ones by about this much (the SDK
#: subtracts 3.5-8 deg, depending on the distance).
_ULTRA_LEAD_DEG = 8.0


class _SocketLink:
    """One TCP client: ``recv`` gives bytes, b"" when idle, None when the client is gone."""

    def __init__(self, conn: socket.socket) -> None:
        self.conn = conn
        conn.settimeout(0.005)

    def recv(self) -> bytes | None:
        try:
            chunk = self.conn.recv(256)
        except TimeoutError:
            return b""
        except OSError:
            return None
        return chunk or None

    def send(self, data: bytes) -> bool:
        try:
            self.conn.sendall(data)
            return True
        except OSError:
            return False


class _PtyLink:
    """The master side of a pseudo-terminal. Like a USB-serial adapter, it is there whether or
    not a client has the port open; bytes no one reads are lost once the tty buffer is full."""

    def __init__(self, master: int) -> None:
        self.master = master
        self.bytes_lost = 0

    def recv(self) -> bytes | None:
        ready, _, _ = select.select([self.master], [], [], 0.005)
        if not ready:
            return b""
        try:
            return os.read(self.master, 256)
        except BlockingIOError:
            return b""
        except OSError:
            return b""  # EIO while no client has the port open

    def send(self, data: bytes) -> bool:
        view = memoryview(data)
        while view:
            try:
                written = os.write(self.master, view)
            except BlockingIOError:
                self.bytes_lost += len(view)
                return True
            except OSError:
                return False
            view = view[written:]
        return True


@dataclass
class EmulatorFaults:
    """Faults to inject; the emulator consumes them as it runs."""

    unplugged_until: float = 0.0
    stalled_until: float = 0.0
    garbage_bytes: int = 0
    truncate_next: bool = False
    #: Line noise: random runs of 1..garbage_max_run bytes, this many a second (0: none).
    garbage_rate_hz: float = 0.0
    garbage_max_run: int = 40


class RPLidarEmulator:
    """One emulated lidar. ``start()`` returns the URL a reader opens."""

    def __init__(
        self,
        scene: Scene,
        pose: Pose2D,
        serial_number: bytes,
        bearing_bound_rad: float = 0.0,
        range_bound_m: float = 0.0,
        rotation_hz: float = 5.5,
        standard_sample_us: int = 500,
        express_sample_us: int = 250,
        seed: int = 0,
        clock=time.monotonic,
        pty: bool = False,
        truth_log_length: int | None = None,
    ) -> None:
        self.scene = scene
        self.pose = pose
        self.info = p.DeviceInfo(
            model=0x18, firmware_minor=29, firmware_major=1, hardware=7, serial_number=serial_number
        )
        self.health = p.DeviceHealth(p.HealthStatus.GOOD, 0)
        self.sample_rate = p.SampleRate(standard_sample_us, express_sample_us)
        self.bearing_bound_rad = bearing_bound_rad
        self.range_bound_m = range_bound_m
        self.rotation_hz = rotation_hz
        self.faults = EmulatorFaults()
        self.clock = clock
        self._rng = np.random.default_rng(seed)
        self._stop = threading.Event()
        self._server: socket.socket | None = None
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()
        #: Every sample sent: (time, true direction in the lidar frame CCW rad, true range m,
        #: reported angle q6, reported distance q2); the newest ``truth_log_length`` (None: all,
        #: for tests; a long-running service passes a bound, ~2000 samples/s add up).
        self.truth_log: deque[tuple[float, float, float, int, int]] = deque(maxlen=truth_log_length)
        #: Every express or ultra capsule sent, in order (``None`` where a scan was restarted).
        self.capsule_log: deque[bytes | None] = deque(maxlen=truth_log_length)
        self.garbage_log: deque[int] = deque(maxlen=truth_log_length)  # the length of every garbage run sent
        self.connections = 0
        #: Every request received: (time, request), to see what a client asked.
        self.requests: list[tuple[float, p.Request]] = []
        self.requests_abandoned = 0
        self.pty = pty
        self._pty_fds: tuple[int, int] | None = None
        self.scan_modes = (
            p.ScanMode(STANDARD_MODE_ID, "Standard", standard_sample_us, 12.0, p.DataType.MEASUREMENT),
            p.ScanMode(EXPRESS_MODE_ID, "Express", express_sample_us, 12.0, p.DataType.MEASUREMENT_CAPSULED),
            p.ScanMode(BOOST_MODE_ID, "Boost", ULTRA_SAMPLE_US, 12.0, p.DataType.MEASUREMENT_CAPSULED_ULTRA),
            p.ScanMode(
                SENSITIVITY_MODE_ID, "Sensitivity", ULTRA_SAMPLE_US, 12.0, p.DataType.MEASUREMENT_CAPSULED_ULTRA
            ),
        )
        self.typical_mode_id = SENSITIVITY_MODE_ID

    # ----- life cycle -----------------------------------------------------------------------
    def start(self) -> str:
        if self.pty:
            master, slave = os.openpty()
            tty.setraw(slave)
            os.set_blocking(master, False)
            self._pty_fds = (master, slave)  # the emulator keeps the slave open: no EIO between clients
            self._thread = threading.Thread(target=self._serve_pty, name="rplidar-emulator-pty", daemon=True)
            self._thread.start()
            return self.url
        server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        server.bind(("127.0.0.1", 0))
        server.listen(1)
        server.settimeout(0.1)
        self._server = server
        self._thread = threading.Thread(
            target=self._serve, name=f"rplidar-emulator-{self.info.serial_hex[:6]}", daemon=True
        )
        self._thread.start()
        return self.url

    @property
    def url(self) -> str:
        """The port a client opens: ``socket://127.0.0.1:PORT``, or the pty's device path."""
        if self._pty_fds is not None:
            return os.ttyname(self._pty_fds[1])
        assert self._server is not None, "start() the emulator first"
        return f"socket://127.0.0.1:{self._server.getsockname()[1]}"

    def close(self) -> None:
        self._stop.set()
        if self._thread:
            self._thread.join(timeout=5)
        if self._server:
            self._server.close()
        if self._pty_fds is not None:
            for fd in self._pty_fds:
                with contextlib.suppress(OSError):
                    os.close(fd)

    def __enter__(self) -> RPLidarEmulator:
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ----- fault injection ------------------------------------------------------------------
    def unplug(self, duration_s: float) -> None:
        """Drop the connection and refuse to talk for ``duration_s`` (a USB unplug)."""
        with self._lock:
            self.faults.unplugged_until = self.clock() + duration_s

    def stall(self, duration_s: float) -> None:
        """Keep the connection but send nothing for ``duration_s`` (a hung device)."""
        with self._lock:
            self.faults.stalled_until = self.clock() + duration_s

    def inject_garbage(self, count: int) -> None:
        """Insert ``count`` random bytes into the stream (line noise)."""
        with self._lock:
            self.faults.garbage_bytes += count

    def line_noise(self, rate_hz: float, max_run: int = 40) -> None:
        """Keep inserting random runs of 1..max_run bytes, ``rate_hz`` a second on average."""
        with self._lock:
            self.faults.garbage_rate_hz = rate_hz
            self.faults.garbage_max_run = max_run

    def truncate_next_packet(self) -> None:
        """Send only part of the next packet (a lost byte run)."""
        with self._lock:
            self.faults.truncate_next = True

    # ----- the device -----------------------------------------------------------------------
    def _serve(self) -> None:
        while not self._stop.is_set():
            try:
                conn, _ = self._server.accept()
            except (TimeoutError, OSError):
                continue
            if self.clock() < self.faults.unplugged_until:
                conn.close()
                continue
            self.connections += 1
            with conn:
                self._session(_SocketLink(conn))

    def _serve_pty(self) -> None:
        link = _PtyLink(self._pty_fds[0])
        while not self._stop.is_set():
            if self.clock() < self.faults.unplugged_until:
                time.sleep(0.01)
                continue
            self.connections += 1
            self._session(link)

    def _session(self, link) -> None:
        parser = p.RequestParser(REQUEST_TIMEOUT_S)
        scanning: str | None = None
        ultra: _UltraScan | None = None
        next_sample_time = 0.0
        sample_index = 0
        express_pending: list[tuple[float, float, float]] = []
        previous_capsule: bytes | None = None
        next_noise = self.clock()
        try:
            while not self._stop.is_set():
                now = self.clock()
                if now < self.faults.unplugged_until:
                    return  # the USB cable is out: the host sees the port vanish
                chunk = link.recv()
                if chunk is None:
                    return
                for request in parser.feed(chunk, now):
                    self.requests.append((now, request))
                    scanning, reply = self._answer(request, scanning)
                    starts_scan = request.command in (p.Command.SCAN, p.Command.FORCE_SCAN, p.Command.EXPRESS_SCAN)
                    if starts_scan and reply is not None:
                        next_sample_time, sample_index, express_pending, previous_capsule = now, 0, [], None
                        ultra = _UltraScan(self, now) if scanning == "ultra" else None
                        self.capsule_log.append(None)
                    if reply and not self._send(link, reply):
                        return
                if scanning == "ultra" and now >= self.faults.stalled_until:
                    payload = ultra.capsules_until(now)
                    if payload:
                        payload, next_noise = self._add_line_noise(payload, now, next_noise)
                        if not self._send(link, payload):
                            return
                elif scanning and now >= self.faults.stalled_until:
                    payload = bytearray()
                    sample_us = self.sample_rate.standard_us if scanning == "standard" else self.sample_rate.express_us
                    while next_sample_time <= now:
                        direction, true_range = self._sample(next_sample_time)
                        if scanning == "standard":
                            start = sample_index > 0 and self._revolution(next_sample_time) != self._revolution(
                                next_sample_time - sample_us * 1e-6
                            )
                            payload += self._node(next_sample_time, start, direction, true_range).encode()
                        else:
                            express_pending.append((next_sample_time, direction, true_range))
                            if len(express_pending) == 32:
                                capsule = self._capsule(express_pending, sample_index == 31)
                                express_pending = []
                                if previous_capsule is not None:
                                    payload += previous_capsule
                                    self.capsule_log.append(previous_capsule)
                                previous_capsule = capsule
                        sample_index += 1
                        next_sample_time += sample_us * 1e-6
                    if payload:
                        payload, next_noise = self._add_line_noise(bytes(payload), now, next_noise)
                        if not self._send(link, payload):
                            return
                time.sleep(0.004)
        finally:
            self.requests_abandoned += parser.requests_abandoned

    def _add_line_noise(self, data: bytes, now: float, next_noise: float) -> tuple[bytes, float]:
        rate = self.faults.garbage_rate_hz
        if rate <= 0:
            return data, now
        while next_noise <= now:
            cut = int(self._rng.integers(0, len(data) + 1))
            run = int(self._rng.integers(1, self.faults.garbage_max_run + 1))
            data = data[:cut] + self._rng.integers(0, 256, run, dtype=np.uint8).tobytes() + data[cut:]
            self.garbage_log.append(run)
            next_noise += float(self._rng.exponential(1.0 / rate))
        return data, next_noise

    def _answer(self, request: p.Request, scanning: str | None) -> tuple[str | None, bytes | None]:
        command = request.command
        if command == p.Command.STOP:
            return None, None
        if command == p.Command.RESET:
            return None, BANNER
        if command == p.Command.GET_INFO:
            return scanning, p.DESCRIPTORS[p.Command.GET_INFO].encode() + self.info.encode()
        if command == p.Command.GET_HEALTH:
            return scanning, p.DESCRIPTORS[p.Command.GET_HEALTH].encode() + self.health.encode()
        if command == p.Command.GET_SAMPLERATE:
            return scanning, p.DESCRIPTORS[p.Command.GET_SAMPLERATE].encode() + self.sample_rate.encode()
        if command in (p.Command.SCAN, p.Command.FORCE_SCAN):
            return "standard", p.DESCRIPTORS[p.Command.SCAN].encode()
        if command == p.Command.EXPRESS_SCAN and request.payload[:1] in (b"\x00", bytes((EXPRESS_MODE_ID,))):
            return "express", p.DESCRIPTORS[p.Command.EXPRESS_SCAN].encode()
        if command == p.Command.EXPRESS_SCAN and request.payload[:1] in (bytes((BOOST_MODE_ID, SENSITIVITY_MODE_ID))):
            return "ultra", ULTRA_DESCRIPTOR.encode()
        if command == p.Command.GET_LIDAR_CONF:
            answer = self._conf(request.payload)
            if answer is not None:
                return scanning, p.conf_descriptor(len(answer)).encode() + answer
        return scanning, None  # SET_MOTOR_PWM, modes not offered and unknown requests: the A1 stays silent

    def _conf(self, payload: bytes) -> bytes | None:
        """The GET_LIDAR_CONF answer (type, then value), or None for entries an A1 does not know."""
        try:
            query = p.LidarConf.decode(payload)
            if query.conf_type == p.ConfType.DESIRED_ROT_FREQ:
                value = struct.pack("<HH", round(self.rotation_hz * 60), 0)  # rpm; the A1 has no PWM reference
            elif query.conf_type == p.ConfType.SCAN_MODE_COUNT:
                value = struct.pack("<H", len(self.scan_modes))
            elif query.conf_type == p.ConfType.SCAN_MODE_TYPICAL:
                value = struct.pack("<H", self.typical_mode_id)
            elif query.conf_type in p.PER_MODE_CONF:
                if query.mode_id >= len(self.scan_modes):
                    return None
                value = self.scan_modes[query.mode_id].conf(p.ConfType(query.conf_type))
            else:
                return None
        except p.ProtocolError:
            return None
        return p.LidarConf(query.conf_type, value).encode()

    def _send(self, link, data: bytes) -> bool:
        with self._lock:
            if self.faults.truncate_next and len(data) > 2:
                data = data[: len(data) // 2]
                self.faults.truncate_next = False
            if self.faults.garbage_bytes:
                cut = int(self._rng.integers(0, len(data) + 1))
                noise = self._rng.integers(0, 256, self.faults.garbage_bytes, dtype=np.uint8).tobytes()
                data = data[:cut] + noise + data[cut:]
                self.faults.garbage_bytes = 0
        return link.send(data)

    # ----- measurements ---------------------------------------------------------------------
    def _revolution(self, t: float) -> int:
        return math.floor(t * self.rotation_hz)

    def _sample(self, t: float) -> tuple[float, float]:
        """The beam's true direction (lidar frame, CCW rad) at time t and the true range
        (inf: no return)."""
        direction = beam_direction(t, self.rotation_hz)
        world = self.pose.heading + direction
        return direction, self.scene.ray_cast((self.pose.x, self.pose.y), world, t)

    def _report(self, t: float, direction: float, true_range: float, bearing_noise: bool = True) -> tuple[int, int]:
        """(angle q6, distance q2) as the device reports them (clockwise degrees, millimetres,
        with bounded noise), logged with the truth."""
        bearing = direction
        if bearing_noise:
            bearing += self._rng.uniform(-self.bearing_bound_rad, self.bearing_bound_rad)
        angle_q6 = int(round((-math.degrees(bearing) % 360.0) * 64)) % (360 * 64)
        if math.isfinite(true_range):
            measured = max(0.0, true_range + self._rng.uniform(-self.range_bound_m, self.range_bound_m))
            distance_q2 = min(int(round(measured * 4000)), 0xFFFF)
        else:
            distance_q2 = 0
        self.truth_log.append((t, direction, true_range, angle_q6, distance_q2))
        return angle_q6, distance_q2

    def _node(self, t: float, start: bool, direction: float, true_range: float) -> p.ScanNode:
        angle_q6, distance_q2 = self._report(t, direction, true_range)
        return p.ScanNode(start, 47 if distance_q2 else 0, angle_q6, distance_q2)

    def _capsule(self, samples: list[tuple[float, float, float]], first: bool) -> bytes:
        """An express capsule for 32 samples. The host interpolates angles between capsule
        start angles, so a start angle with bearing noise would spread it over the capsule
        (and could reverse two capsules): start angles carry the true direction, offsets are
        zero, and only ranges are noisy in this mode."""
        reported = [self._report(t, d, r, bearing_noise=False) for t, d, r in samples]
        distances = [q2 & 0xFFFC for _, q2 in reported]
        cabins = tuple(p.Cabin(distances[2 * k], distances[2 * k + 1], 0) for k in range(16))
        return p.ExpressCapsule(reported[0][0], first, cabins).encode()


class _UltraScan:
    """The Boost / Sensitivity stream of one scan: ultra capsules of 96 samples. The SDK
    reports a sample at its raw angle (interpolated between two capsules' start angles) less
    a compensation that depends on the reported distance; the emulated beam measures along
    that reported angle (found by fixed-point iteration), so every reported sample is a ray
    cast at its reported angle and time, with range noise, quantised as the format does."""

    SAMPLES = 96

    def __init__(self, emulator: RPLidarEmulator, t0: float) -> None:
        self.e = emulator
        self.t0 = t0
        self.period_s = ULTRA_SAMPLE_US * 1e-6
        self.index = 0  # the next capsule to send
        self._first_major: tuple[int, tuple] | None = None  # (capsule index, its first sample), cached

    def _start_q6(self, k: int) -> int:
        t = self.t0 + k * self.SAMPLES * self.period_s
        device_deg = -math.degrees(beam_direction(t, self.e.rotation_hz)) + _ULTRA_LEAD_DEG
        return round(device_deg * 64) % p.FULL_TURN_Q6

    def _raw_q16(self, k: int) -> list[int]:
        a = p.UltraCapsule(self._start_q6(k), False, ())
        b = p.UltraCapsule(self._start_q6(k + 1), False, ())
        return p.ultra_raw_angles_q16(a, b)

    def _measure(self, t: float, raw_q16: int, quantise) -> tuple:
        """(reported mm, truth row) of the sample at raw angle ``raw_q16``: a ray cast along the
        angle the SDK will report for it, the reported distance quantised by ``quantise``."""
        noise = self.e._rng.uniform(-self.e.range_bound_m, self.e.range_bound_m)
        angle_q6 = p.ultra_angle_q6(raw_q16, 0xFFFF)
        for _ in range(6):
            direction = -math.radians(angle_q6 / 64)
            true_range = self.e.scene.ray_cast((self.e.pose.x, self.e.pose.y), self.e.pose.heading + direction, t)
            mm = quantise(round(max(0.0, true_range + noise) * 1000)) if math.isfinite(true_range) else 0
            reported = p.ultra_angle_q6(raw_q16, mm << 2)
            if mm == 0 or reported == angle_q6:
                return mm, (t, direction, true_range, reported, mm << 2)
            angle_q6 = reported
        return 0, (t, direction, true_range, p.ultra_angle_q6(raw_q16, 0), 0)  # no fixed point: no return

    @staticmethod
    def _major_quantiser(mm: int) -> int:
        return p.varbitscale_decode(p.varbitscale_encode(mm))[0] if mm <= p.ULTRA_MAX_MM else 0

    @staticmethod
    def _predict_quantiser(base: int, level: int):
        def quantise(mm: int) -> int:
            predict = round((mm - base) / (1 << level))
            value = (predict << level) + base
            return value if -0x1FF <= predict <= 0x1FE and value > 0 else 0

        return quantise

    def _first(self, k: int) -> tuple:
        """Capsule k's first sample (cached: capsule k - 1's last cabin predicts from it)."""
        if self._first_major is None or self._first_major[0] != k:
            t = self.t0 + k * self.SAMPLES * self.period_s
            self._first_major = (k, self._measure(t, self._raw_q16(k)[0], self._major_quantiser))
        return self._first_major[1]

    def capsules_until(self, now: float) -> bytes:
        """The capsules whose samples, and the next capsule's first, have all been taken."""
        out = b""
        while self.t0 + (self.index + 1) * self.SAMPLES * self.period_s <= now:
            out += self._capsule(self.index)
            self.index += 1
        return out

    def _capsule(self, k: int) -> bytes:
        raw = self._raw_q16(k)
        t = [self.t0 + (k * self.SAMPLES + i) * self.period_s for i in range(self.SAMPLES)]
        firsts = [self._first(k)] + [self._measure(t[3 * c], raw[3 * c], self._major_quantiser) for c in range(1, 32)]
        first_next = self._first(k + 1)  # after this capsule's: the cache then holds the next one
        majors = [mm for mm, _ in firsts] + [first_next[0]]
        cabins = []
        samples = {3 * c: firsts[c] for c in range(32)}
        for c in range(32):
            major, level = p.varbitscale_decode(p.varbitscale_encode(majors[c]))
            nxt, nxt_level = p.varbitscale_decode(p.varbitscale_encode(majors[c + 1]))
            base1, level1 = (nxt, nxt_level) if major == 0 and nxt else (major, level)
            predicts = []
            for i, (base, shift) in ((3 * c + 1, (base1, level1)), (3 * c + 2, (nxt, nxt_level))):
                mm, row = self._measure(t[i], raw[i], self._predict_quantiser(base, shift))
                samples[i] = (mm, row)
                predicts.append(0x1FF if mm == 0 else (mm - base) >> shift)
            cabins.append(p.UltraCabin(p.varbitscale_encode(major), *predicts))
        for i in range(self.SAMPLES):
            self.e.truth_log.append(samples[i][1])
        capsule = p.UltraCapsule(self._start_q6(k), k == 0, tuple(cabins)).encode()
        self.e.capsule_log.append(capsule)
        return capsule


def main(argv: list[str] | None = None) -> int:
    """Serve one emulated lab lidar on a pty or a TCP port until Ctrl-C (or ``--seconds``)."""
    parser = argparse.ArgumentParser(prog="python -m hilloc.devices.rplidar.emulator", description=main.__doc__)
    parser.add_argument("--pty", action="store_true", help="serve a pseudo-terminal instead of a TCP port")
    parser.add_argument("--seconds", type=float, default=None, help="stop after this long (default: Ctrl-C)")
    args = parser.parse_args(argv)
    emulator = RPLidarEmulator(Scene(), lab.LIDAR_POSES[0], bytes(range(16)), pty=args.pty)
    print(emulator.start(), flush=True)
    try:
        emulator._stop.wait(args.seconds)
    except KeyboardInterrupt:
        pass
    finally:
        emulator.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""An RPLidar A1M8 that speaks the real binary protocol on a TCP socket (``socket://`` URL).

It answers STOP, RESET (with the A1's ASCII banner), GET_INFO, GET_HEALTH,
GET_SAMPLERATE, SCAN, FORCE_SCAN and the legacy EXPRESS_SCAN; it ignores
SET_MOTOR_PWM as the A1 does. Ranges come from ray casting a ``Scene`` at each
sample's time from the lidar's true pose, with noise drawn inside
(``bearing_bound_rad``, ``range_bound_m``), quantised as the device does.
Bytes leave no faster than 115200 baud allows, at the A1's sample and
rotation rates. Faults can be injected while it runs: unplug, garbage,
stall, truncated packets.

The motor: on a real A1 the USB adapter's DTR line drives it. A TCP socket
carries no DTR (pyserial's socket:// ignores it), so this emulator spins
whenever a client is connected.
"""

from __future__ import annotations

import math
import socket
import threading
import time
from collections import deque
from dataclasses import dataclass

import numpy as np

from hilloc.devices.rplidar import protocol as p
from hilloc.simulation.scans import beam_direction
from hilloc.simulation.scene import Scene
from hilloc.simulation.world import Pose2D

BANNER = b"RP LIDAR System.\r\nFirmware Ver 1.29 - rc1, HW Ver 7\r\nModel: 18\r\n"
BYTES_PER_SECOND = p.BAUD_RATE / 10  # 8N1: ten bits a byte


@dataclass
class EmulatorFaults:
    """Faults to inject; the emulator consumes them as it runs."""

    unplugged_until: float = 0.0
    stalled_until: float = 0.0
    garbage_bytes: int = 0
    truncate_next: bool = False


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
        self.connections = 0

    # ----- life cycle -----------------------------------------------------------------------
    def start(self) -> str:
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
        assert self._server is not None, "start() the emulator first"
        return f"socket://127.0.0.1:{self._server.getsockname()[1]}"

    def close(self) -> None:
        self._stop.set()
        if self._thread:
            self._thread.join(timeout=5)
        if self._server:
            self._server.close()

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
                conn.settimeout(0.005)
                self._session(conn)

    def _session(self, conn: socket.socket) -> None:
        buffer = bytearray()
        scanning: str | None = None
        next_sample_time = 0.0
        sample_index = 0
        express_pending: list[tuple[float, float, float]] = []
        previous_capsule: bytes | None = None
        while not self._stop.is_set():
            now = self.clock()
            if now < self.faults.unplugged_until:
                return  # the USB cable is out: the host sees the port vanish
            try:
                chunk = conn.recv(256)
                if not chunk:
                    return
                buffer += chunk
            except TimeoutError:
                pass
            except OSError:
                return
            while buffer:
                if buffer[0] != p.SYNC_REQUEST:
                    del buffer[0]
                    continue
                if len(buffer) < 2:
                    break
                command = buffer[1]
                size = 0
                if command & 0x80:
                    if len(buffer) < 3 or len(buffer) < 4 + buffer[2]:
                        break
                    size = 2 + buffer[2]
                del buffer[: 2 + size]
                scanning, reply = self._answer(command, scanning)
                if scanning and reply is not None:
                    next_sample_time, sample_index, express_pending, previous_capsule = now, 0, [], None
                if reply and not self._send(conn, reply):
                    return
            if scanning and now >= self.faults.stalled_until:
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
                            previous_capsule = capsule
                    sample_index += 1
                    next_sample_time += sample_us * 1e-6
                if payload and not self._send(conn, bytes(payload)):
                    return
            time.sleep(0.004)

    def _answer(self, command: int, scanning: str | None) -> tuple[str | None, bytes | None]:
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
        if command == p.Command.EXPRESS_SCAN:
            return "express", p.DESCRIPTORS[p.Command.EXPRESS_SCAN].encode()
        return scanning, None  # SET_MOTOR_PWM and unknown commands: the A1 stays silent

    def _send(self, conn: socket.socket, data: bytes) -> bool:
        with self._lock:
            if self.faults.truncate_next and len(data) > 2:
                data = data[: len(data) // 2]
                self.faults.truncate_next = False
            if self.faults.garbage_bytes:
                cut = int(self._rng.integers(0, len(data) + 1))
                noise = self._rng.integers(0, 256, self.faults.garbage_bytes, dtype=np.uint8).tobytes()
                data = data[:cut] + noise + data[cut:]
                self.faults.garbage_bytes = 0
        try:
            conn.sendall(data)
            return True
        except OSError:
            return False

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

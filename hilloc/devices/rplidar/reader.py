"""A threaded RPLidar A1 reader over pyserial that survives what real lidars do.

Why not pyrplidar (0.1.2): it validates nothing in standard scans (no
start/inverse-start or check-bit test, so one lost byte shifts every later
sample), skips the express capsules' sync nibbles and checksum, never sends
STOP or flushes before a scan, swallows ``SerialException`` on open, reads the
health error code big-endian and prints to stdout; ``set_motor_pwm`` always
clears DTR and so cannot stop an A1. The protocol layer here
(``hilloc.devices.rplidar.protocol``) is checked against bytes captured from a
real device, and this reader adds: resynchronisation on garbage that never
invents a sample (``hilloc.devices.rplidar.stream``), a timeout on
a stalled device, reconnection after an unplug, and counters of every byte and
scan dropped.

The port is a device path or any pyserial URL (``socket://host:port``,
``rfc2217://``), which is how the emulators stand in for lidars. The motor of
an A1 runs while the adapter's DTR line is cleared: the reader clears it on
start and sets it on stop; on a pty or a socket the ioctl is unavailable,
which is counted, not fatal.

Units: the device reports clockwise degrees and millimetres; the reader emits
counter-clockwise radians in (-pi, pi] and metres (``hilloc.frames``).
"""

from __future__ import annotations

import contextlib
import math
import time
from dataclasses import dataclass, field

import numpy as np
import serial

from hilloc.devices.rplidar import protocol as p
from hilloc.devices.rplidar.stream import ExpressScanStream, StandardScanStream
from hilloc.devices.threaded import DeviceReader
from hilloc.frames import LidarScan

BYTES_PER_SECOND = p.BAUD_RATE / 10
_MIN_NODES_BEFORE_WRAP = 16


class DeviceError(RuntimeError):
    """The device answered, but not as a healthy A1 should (names the port and the reason)."""


@dataclass(frozen=True)
class ReaderHealth:
    """Counters a caller can read at any time (a snapshot)."""

    connected: bool = False
    device_serial: str | None = None
    firmware: str | None = None
    bytes_received: int = 0
    bytes_dropped: int = 0
    resyncs: int = 0
    nodes: int = 0
    invalid_nodes: int = 0
    scans: int = 0
    scans_dropped: int = 0
    connects: int = 0
    disconnects: int = 0
    timeouts: int = 0
    dtr_unavailable: int = 0
    last_error: str | None = None


@dataclass
class _Revolution:
    angles_deg: list[float] = field(default_factory=list)
    distances_mm: list[float] = field(default_factory=list)
    quality: list[int] = field(default_factory=list)
    times: list[float] = field(default_factory=list)
    nodes: int = 0  # with the invalid ones
    last_angle_deg: float = 0.0
    from_wrap: bool = False  # begun where the angle passed 0 deg, not at a start flag
    streamed: int = 0  # valid samples already emitted as sectors (``sectors=True``)


class RPLidarReader(DeviceReader[LidarScan]):
    """Reads full revolutions from one lidar into a bounded queue of ``LidarScan`` frames.

    ``expected_serial`` (32 hex digits from GET_INFO) makes a lidar on the wrong port an
    error rather than a silently swapped pose. The newest scans win when the queue is
    full; the older ones dropped are counted.

    ``sectors``: stream each read's new samples as soon as they arrive, as a ``LidarScan``
    sector of the current revolution (``ends_revolution`` on the one that closes it; it may
    hold no sample), instead of whole revolutions; the queue then holds ``queue_size`` x 32.
    """

    def __init__(
        self,
        lidar_id: str,
        port: str,
        *,
        expected_serial: str | None = None,
        scan_mode: str = "standard",
        queue_size: int = 8,
        timeout_s: float = 1.0,
        reconnect_delay_s: float = 0.2,
        clock=time.monotonic,
        sectors: bool = False,
    ) -> None:
        if not port:
            raise ValueError(f"lidar {lidar_id!r}: port is empty; give a device path or a pyserial URL")
        if scan_mode not in ("standard", "express"):
            raise ValueError(f"lidar {lidar_id!r}: scan_mode must be 'standard' or 'express', got {scan_mode!r}")
        super().__init__(f"rplidar-{lidar_id}", ReaderHealth(), queue_size * (32 if sectors else 1), reconnect_delay_s)
        self.sectors = sectors
        self.lidar_id = lidar_id
        self.port = port
        self.expected_serial = expected_serial.upper() if expected_serial else None
        self.scan_mode = scan_mode
        self.timeout_s = timeout_s
        self.clock = clock

    def _connect_and_read(self) -> None:
        port = self._open()
        try:
            self._session(port)
        finally:
            self._close(port)

    def _open(self) -> serial.SerialBase:
        try:
            port = serial.serial_for_url(self.port, baudrate=p.BAUD_RATE, timeout=0.005, do_not_open=True)
            port.open()
        except (serial.SerialException, OSError, ValueError) as e:
            raise DeviceError(f"lidar {self.lidar_id!r}: cannot open port {self.port!r}: {e}") from e
        self._set_motor(port, running=True)
        self._count(connected=True, connects=1)
        return port

    def _close(self, port: serial.SerialBase) -> None:
        # The device may already be gone: each step is best effort.
        with contextlib.suppress(Exception):
            port.write(p.encode_request(p.Command.STOP))
            port.flush()
        self._set_motor(port, running=False)
        with contextlib.suppress(Exception):
            port.close()
        self._count(connected=False, disconnects=1)

    def _set_motor(self, port: serial.SerialBase, running: bool) -> None:
        """A1: DTR cleared spins the motor (SET_MOTOR_PWM is ignored by the A1)."""
        try:
            port.dtr = not running
        except (serial.SerialException, OSError, ValueError):
            self._count(dtr_unavailable=1)

    def _session(self, port: serial.SerialBase) -> None:
        port.write(p.encode_request(p.Command.STOP))
        time.sleep(0.02)  # >= 1 ms after STOP; an A1 after RESET prints a banner for ~20 ms
        self._drain(port)
        info = p.DeviceInfo.decode(self._request(port, p.Command.GET_INFO))
        if self.expected_serial and info.serial_hex != self.expected_serial:
            raise DeviceError(
                f"lidar {self.lidar_id!r}: port {self.port!r} has serial {info.serial_hex}, "
                f"expected {self.expected_serial}"
            )
        self._count(device_serial=info.serial_hex, firmware=info.firmware)
        health = p.DeviceHealth.decode(self._request(port, p.Command.GET_HEALTH))
        if health.status == p.HealthStatus.ERROR:
            port.write(p.encode_request(p.Command.RESET))
            time.sleep(0.05)
            raise DeviceError(f"lidar {self.lidar_id!r}: health error code {health.error_code:#06x}; RESET sent")
        if self.scan_mode == "express":
            port.write(p.express_scan_request())
            self._expect_descriptor(port, p.Command.EXPRESS_SCAN)
            self._stream(port, info.serial_hex, express=True)
        else:
            port.write(p.encode_request(p.Command.SCAN))
            self._expect_descriptor(port, p.Command.SCAN)
            self._stream(port, info.serial_hex, express=False)

    def _drain(self, port: serial.SerialBase) -> None:
        """Drop whatever the device still sends (old scan data, the RESET banner)."""
        port.reset_input_buffer()
        deadline = self.clock() + 0.05
        while self.clock() < deadline:
            junk = port.read(4096)
            if junk:
                self._count(bytes_received=len(junk), bytes_dropped=len(junk))

    def _read_exactly(self, port: serial.SerialBase, size: int, what: str) -> bytes:
        data = bytearray()
        deadline = self.clock() + self.timeout_s
        while len(data) < size:
            if self._stop.is_set():
                raise DeviceError(f"lidar {self.lidar_id!r}: stopped while reading {what}")
            chunk = port.read(size - len(data))
            if chunk:
                data += chunk
            elif self.clock() > deadline:
                self._count(timeouts=1)
                raise TimeoutError(
                    f"lidar {self.lidar_id!r}: {what}: got {len(data)} of {size} bytes in {self.timeout_s} s"
                )
        self._count(bytes_received=size)
        return bytes(data)

    def _expect_descriptor(self, port: serial.SerialBase, command: p.Command) -> p.ResponseDescriptor:
        raw = self._read_exactly(port, p.ResponseDescriptor.SIZE, f"descriptor of {command.name}")
        got = p.ResponseDescriptor.decode(raw)
        if got != p.DESCRIPTORS[command]:
            raise DeviceError(
                f"lidar {self.lidar_id!r}: {command.name} answered {got}, expected {p.DESCRIPTORS[command]}"
            )
        return got

    def _request(self, port: serial.SerialBase, command: p.Command) -> bytes:
        port.write(p.encode_request(command))
        descriptor = self._expect_descriptor(port, command)
        return self._read_exactly(port, descriptor.length, f"{command.name} payload")

    def _stream(self, port: serial.SerialBase, serial_hex: str, express: bool) -> None:
        decoder = ExpressScanStream() if express else StandardScanStream()
        revolution: _Revolution | None = None  # None until the first start flag
        last_data = self.clock()
        last_stamp = -math.inf
        dropped = resyncs = 0
        while not self._stop.is_set():
            # Whatever arrives within the port's 5 ms timeout, in one call: pyserial's socket://
            # reports in_waiting as 0 or 1, and a read per byte costs more CPU than the data.
            chunk = port.read(4096)
            now = self.clock()
            if not chunk:
                if now - last_data > self.timeout_s:
                    self._count(timeouts=1)
                    raise TimeoutError(f"lidar {self.lidar_id!r}: no scan data for {self.timeout_s} s")
                continue
            last_data = now
            self._count(bytes_received=len(chunk))
            samples = decoder.feed(chunk)
            received = decoder.position
            nodes = []
            for s in samples:
                # Back-dated by the bytes behind it, never before the sample before it (a
                # socket delivers bursts faster than the baud rate).
                t = max(now - (received - s.position) / BYTES_PER_SECOND, last_stamp)
                last_stamp = t
                nodes.append((s.start, s.quality, s.angle_deg, s.distance_mm, t))
            if decoder.bytes_dropped != dropped or decoder.resyncs != resyncs:
                self._count(bytes_dropped=decoder.bytes_dropped - dropped, resyncs=decoder.resyncs - resyncs)
                dropped, resyncs = decoder.bytes_dropped, decoder.resyncs
            revolution = self._assemble(nodes, revolution, serial_hex)

    def _assemble(self, nodes, revolution: _Revolution | None, serial_hex: str) -> _Revolution | None:
        invalid = 0
        for start, quality, angle_deg, distance_mm, t in nodes:
            # A turn ends at the start flag; if the flagged node was lost to garbage, where the
            # angle goes back past 0 deg (a few nodes in, so a flag just before 360 counts once).
            wrapped = (
                revolution is not None
                and revolution.nodes > _MIN_NODES_BEFORE_WRAP
                and angle_deg < revolution.last_angle_deg - 180.0
            )
            # With bearing noise the node before the flagged one may already read past 0 deg:
            # the flag then belongs to the turn the wrap began.
            flag_of_this_turn = (
                start and revolution is not None and revolution.from_wrap
                and revolution.nodes <= _MIN_NODES_BEFORE_WRAP
            )  # fmt: skip
            if (start and not flag_of_this_turn) or wrapped:
                if revolution is not None and revolution.times:
                    self._emit(revolution, serial_hex)
                revolution = _Revolution(from_wrap=not start)
            if revolution is None:
                continue  # the partial revolution before the first start flag
            revolution.nodes += 1
            revolution.last_angle_deg = angle_deg
            if distance_mm == 0:
                invalid += 1
                continue
            revolution.angles_deg.append(angle_deg)
            revolution.distances_mm.append(distance_mm)
            revolution.quality.append(quality)
            revolution.times.append(t)
        self._count(nodes=len(nodes), invalid_nodes=invalid)
        if self.sectors and revolution is not None and len(revolution.times) > revolution.streamed:
            self._emit(revolution, serial_hex, ends_revolution=False)
        return revolution

    def _emit(self, revolution: _Revolution, serial_hex: str, ends_revolution: bool = True) -> None:
        """Queue the revolution, or with ``sectors`` its samples not yet streamed."""
        first = revolution.streamed if self.sectors else 0
        revolution.streamed = len(revolution.times)
        angles = np.radians(-np.asarray(revolution.angles_deg[first:], dtype=float))
        angles = np.where(angles <= -math.pi, angles + 2 * math.pi, angles)
        times = np.asarray(revolution.times[first:], dtype=float)
        t_first, t_last = (float(times[0]), float(times[-1])) if times.size else (revolution.times[-1],) * 2
        scan = LidarScan(
            lidar_id=self.lidar_id,
            serial=serial_hex,
            t_start_s=t_first,
            t_end_s=t_last,
            wall_time_s=time.time() - (self.clock() - t_last),
            angles_rad=angles,
            ranges_m=np.asarray(revolution.distances_mm[first:], dtype=float) / 1000.0,
            quality=np.asarray(revolution.quality[first:], dtype=np.uint8),
            sample_times_s=times,
            ends_revolution=ends_revolution,
        )
        if self._put_newest(scan):
            self._count(scans_dropped=1)
        self._count(scans=int(ends_revolution))

"""`hilloc probe`: open every configured device, show what it delivers, say which does not.

The first thing to run on the lab PC. Per lidar: its identity (GET_INFO, GET_HEALTH, asked
once before scanning), then scans through the same reader ``hilloc live`` uses: revolutions
and samples per second, bytes dropped, the background learned from the first scans and the
bar candidates per scan after it. For OptiTrack: the server's name and NatNet version, every
rigid body it streams with its frames, rate and last floor pose, and the datagrams rejected
(not from the server). A device *delivered* when it gave at least one scan (lidar) or one
frame of the robot's rigid body (NatNet).
"""

from __future__ import annotations

import math
import queue
import sys
import time
from dataclasses import dataclass, field
from typing import TextIO

import serial

from hilloc.config import Calibration, Hardware
from hilloc.devices.natnet.reader import NatNetReader
from hilloc.devices.rplidar import protocol as p
from hilloc.devices.rplidar.reader import RPLidarReader
from hilloc.perception.bar_detector import BackgroundModel, DetectorConfig, detect_bars

NATNET = "natnet"
BACKGROUND_SCANS = 10


@dataclass
class LidarProbe:
    lidar_id: str
    port: str
    scan_mode: str
    model: str | None = None
    firmware: str | None = None
    serial: str | None = None
    health: str | None = None
    scans: int = 0
    samples: int = 0
    first_scan_s: float | None = None
    last_scan_s: float | None = None
    dropped_bytes: int = 0
    background: BackgroundModel | None = None
    candidates: int = 0
    scans_after_background: int = 0
    error: str | None = None

    @property
    def delivered(self) -> bool:
        return self.scans > 0

    def _per_second(self, count: int) -> float | None:
        if self.first_scan_s is None or self.last_scan_s is None or self.last_scan_s <= self.first_scan_s:
            return None
        return (count - 1) / (self.last_scan_s - self.first_scan_s)

    @property
    def revolutions_per_s(self) -> float | None:
        return self._per_second(self.scans)

    @property
    def samples_per_s(self) -> float | None:
        rate = self.revolutions_per_s
        return None if rate is None else rate * self.samples / self.scans

    @property
    def background_learned(self) -> bool:
        return self.background is not None and self.background.scans_learned >= BACKGROUND_SCANS

    @property
    def candidates_per_scan(self) -> float | None:
        return self.candidates / self.scans_after_background if self.scans_after_background else None

    def as_json(self) -> dict:
        return {
            "port": self.port, "model": self.model, "firmware": self.firmware, "serial": self.serial,
            "health": self.health, "scan_mode": self.scan_mode, "revolutions_per_s": self.revolutions_per_s,
            "samples_per_s": self.samples_per_s, "dropped_bytes": self.dropped_bytes,
            "background_learned": self.background_learned, "bar_candidates_per_scan": self.candidates_per_scan,
        }  # fmt: skip


@dataclass
class BodyProbe:
    frames: int = 0
    first_s: float | None = None
    last_s: float | None = None
    last: tuple[float, float, float] | None = None  # x_m, y_m, heading_rad

    @property
    def rate_hz(self) -> float | None:
        if self.first_s is None or self.last_s is None or self.last_s <= self.first_s:
            return None
        return (self.frames - 1) / (self.last_s - self.first_s)


@dataclass
class NatNetProbe:
    server: str
    robot_body: str
    server_name: str | None = None
    server_version: str | None = None
    bodies: dict[str, BodyProbe] = field(default_factory=dict)
    rejected: int = 0
    last_rejected: str | None = None
    error: str | None = None

    @property
    def delivered(self) -> bool:
        return self.robot_body in self.bodies and self.bodies[self.robot_body].frames > 0

    def as_json(self) -> dict:
        return {
            "server_version": self.server_version,
            "bodies": {name: {"frames": b.frames, "rate_hz": b.rate_hz, "last": list(b.last) if b.last else None}
                       for name, b in self.bodies.items()},
            "rejected": self.rejected,
        }  # fmt: skip


@dataclass
class ProbeResult:
    lidars: dict[str, LidarProbe]
    natnet: NatNetProbe | None

    def failures(self) -> list[str]:
        """One line per device that did not deliver, naming it and why."""
        out = []
        for lidar in self.lidars.values():
            if not lidar.delivered:
                out.append(f"{lidar.lidar_id} ({lidar.port}): no scans" + (f": {lidar.error}" if lidar.error else ""))
        n = self.natnet
        if n is not None and not n.delivered:
            why = n.error or (f"rigid body {n.robot_body!r} not in the frames" if n.bodies else "no frames")
            out.append(f"natnet ({n.server}): no frames of {n.robot_body!r}: {why}")
        return out

    def as_json(self) -> dict:
        return {"lidars": {k: v.as_json() for k, v in self.lidars.items()},
                "natnet": self.natnet.as_json() if self.natnet else None}  # fmt: skip


def _model_name(model: int) -> str:
    """Slamtec's model byte: major series in the high nibble, sub-model in the low (0x18: A1M8)."""
    return f"A{model >> 4}M{model & 0xF} (0x{model:02X})"


def query_lidar(port: str, timeout_s: float = 1.0) -> tuple[p.DeviceInfo, p.DeviceHealth]:
    """GET_INFO and GET_HEALTH once, on a port opened only for them (STOP first, the input
    drained, as the reader does)."""
    device = serial.serial_for_url(port, baudrate=p.BAUD_RATE, timeout=0.005)
    try:
        device.write(p.encode_request(p.Command.STOP))
        time.sleep(0.02)
        device.reset_input_buffer()
        deadline = time.monotonic() + 0.05
        while time.monotonic() < deadline:  # what a scanning device still sends
            device.read(4096)
        device.timeout = timeout_s

        def ask(command: p.Command) -> bytes:
            device.write(p.encode_request(command))
            raw = device.read(p.ResponseDescriptor.SIZE)
            if len(raw) < p.ResponseDescriptor.SIZE:
                raise p.ProtocolError(f"no answer to {command.name} within {timeout_s} s ({len(raw)} bytes)")
            descriptor = p.ResponseDescriptor.decode(raw)
            if descriptor != p.DESCRIPTORS[command]:
                raise p.ProtocolError(f"{command.name} answered {descriptor}, expected {p.DESCRIPTORS[command]}")
            return device.read(descriptor.length)

        return p.DeviceInfo.decode(ask(p.Command.GET_INFO)), p.DeviceHealth.decode(ask(p.Command.GET_HEALTH))
    finally:
        device.close()


def _health_text(health: p.DeviceHealth) -> str:
    name = health.status.name.capitalize()
    return name if health.status == p.HealthStatus.GOOD else f"{name} (code 0x{health.error_code:04X})"


def probe(hardware: Hardware, seconds: float, only: set[str] | None = None, detector: DetectorConfig | None = None,
          out: TextIO | None = None, live_view: bool | None = None) -> ProbeResult:  # fmt: skip
    """Probe the devices of ``hardware`` (those named in ``only``: lidar ids and "natnet")
    for ``seconds``; a table on ``out`` while it runs (live on a terminal) and at the end."""
    detector = detector or DetectorConfig(bar_radius_m=hardware.bar_radius_m)
    lidars = {h.lidar_id: LidarProbe(h.lidar_id, h.port, h.scan_mode) for h in hardware.lidars
              if only is None or h.lidar_id in only}  # fmt: skip
    natnet = None
    if only is None or NATNET in only:
        nn = hardware.natnet
        natnet = NatNetProbe(f"{nn.server}:{nn.command_port}", nn.robot_body)
    readers: dict[str, RPLidarReader] = {}
    for h in hardware.lidars:
        if h.lidar_id not in lidars:
            continue
        lidar = lidars[h.lidar_id]
        try:
            info, health = query_lidar(h.port)
            lidar.model, lidar.firmware, lidar.serial = _model_name(info.model), info.firmware, info.serial_hex
            lidar.health = _health_text(health)
        except (serial.SerialException, OSError, ValueError) as e:  # ProtocolError is a ValueError
            lidar.error = f"{type(e).__name__}: {e}"
        readers[h.lidar_id] = RPLidarReader(h.lidar_id, h.port, expected_serial=h.serial, scan_mode=h.scan_mode,
                                            timeout_s=1.0).start()  # fmt: skip
    mocap = None
    if natnet is not None:
        nn = hardware.natnet
        mocap = NatNetReader((nn.server, nn.command_port), (nn.robot_body,), up_axis=nn.up_axis,
                             local_address=nn.local_address, multicast_group=nn.multicast_group,
                             data_port=nn.data_port, every_body=True).start()  # fmt: skip
    result = ProbeResult(lidars, natnet)
    live_view = (out is not None and out.isatty()) if live_view is None else live_view
    try:
        _run(result, readers, mocap, seconds, detector, out, live_view)
    finally:
        for reader in [*readers.values(), *([mocap] if mocap else [])]:
            reader.stop()
        _collect(result, readers, mocap, detector)
    if out is not None:
        _console(out).print(table(result))
    return result


def _run(result, readers, mocap, seconds, detector, out, live_view) -> None:
    start = time.monotonic()
    if live_view and out is not None:
        from rich.live import Live

        with Live(table(result), console=_console(out), refresh_per_second=4, transient=True) as view:
            while time.monotonic() - start < seconds:
                _collect(result, readers, mocap, detector)
                view.update(table(result))
                time.sleep(0.1)
        return
    last_line = start
    while time.monotonic() - start < seconds:
        _collect(result, readers, mocap, detector)
        now = time.monotonic()
        if out is not None and now - last_line >= 2.0:
            last_line = now
            parts = [f"{k} {v.scans} scans" for k, v in result.lidars.items()]
            if result.natnet:
                parts.append(f"natnet {sum(b.frames for b in result.natnet.bodies.values())} frames")
            out.write(f"probe {now - start:.0f}/{seconds:.0f} s: " + ", ".join(parts) + "\n")
        time.sleep(0.05)


def _collect(result: ProbeResult, readers, mocap, detector: DetectorConfig) -> None:
    """Take what the readers queued into the figures."""
    for lidar_id, reader in readers.items():
        lidar = result.lidars[lidar_id]
        while True:
            try:
                scan = reader.frames.get_nowait()
            except queue.Empty:
                break
            lidar.scans += 1
            lidar.samples += len(scan)
            lidar.first_scan_s = scan.t_end_s if lidar.first_scan_s is None else lidar.first_scan_s
            lidar.last_scan_s = scan.t_end_s
            if lidar.background is None:
                lidar.background = BackgroundModel(detector.bins)
            if lidar.background.scans_learned < BACKGROUND_SCANS:
                lidar.background.learn(scan)
            else:
                lidar.candidates += len(detect_bars(scan, lidar.background, detector))
                lidar.scans_after_background += 1
        h = reader.health()
        lidar.dropped_bytes = h.bytes_dropped
        lidar.serial = lidar.serial or h.device_serial
        lidar.firmware = lidar.firmware or h.firmware
        lidar.error = h.last_error or lidar.error
    if mocap is None or result.natnet is None:
        return
    n = result.natnet
    while True:
        try:
            frame = mocap.frames.get_nowait()
        except queue.Empty:
            break
        for pose in frame.bodies:
            body = n.bodies.setdefault(pose.name, BodyProbe())
            if not pose.tracking_valid:
                continue
            body.frames += 1
            body.first_s = frame.t_received_s if body.first_s is None else body.first_s
            body.last_s = frame.t_received_s
            body.last = (pose.x_m, pose.y_m, pose.heading_rad)
    h = mocap.health()
    n.server_name, n.server_version = h.server_name, h.server_version
    n.rejected, n.last_rejected, n.error = h.rejected, h.last_rejected, h.last_error


def _console(out: TextIO):
    from rich.console import Console

    return Console(file=out, width=None if out.isatty() else 200, highlight=False)


def _fmt(value: float | None, digits: int = 1) -> str:
    return "-" if value is None or not math.isfinite(value) else f"{value:.{digits}f}"


def table(result: ProbeResult):
    """The figures as rich tables: the lidars, the NatNet server, its rigid bodies."""
    from rich.console import Group
    from rich.table import Table

    parts = []
    if result.lidars:
        t = Table(title="lidars", title_justify="left")
        for name in ("lidar", "port", "model", "firmware", "serial", "health", "scan mode", "rev/s", "samples/s",
                     "dropped bytes", "background", "bar candidates/scan", "status"):  # fmt: skip
            t.add_column(name, no_wrap=name in ("serial", "port"))
        for lidar in result.lidars.values():
            background = (
                "learned"
                if lidar.background_learned
                else (f"{lidar.background.scans_learned if lidar.background else 0}/{BACKGROUND_SCANS} scans")
            )
            t.add_row(
                lidar.lidar_id, lidar.port, lidar.model or "?", lidar.firmware or "?", lidar.serial or "?",
                lidar.health or "?", lidar.scan_mode, _fmt(lidar.revolutions_per_s, 2), _fmt(lidar.samples_per_s, 0),
                str(lidar.dropped_bytes), background, _fmt(lidar.candidates_per_scan, 2),
                "ok" if lidar.delivered else f"NO SCANS {lidar.error or ''}".strip(),
            )  # fmt: skip
        parts.append(t)
    n = result.natnet
    if n is not None:
        t = Table(title="OptiTrack (NatNet)", title_justify="left")
        for name in ("server", "name", "NatNet", "datagrams rejected", "status"):
            t.add_column(name)
        rejected = f"{n.rejected}" + (f" (last from {n.last_rejected})" if n.last_rejected else "")
        status = "ok" if n.delivered else f"NO FRAMES OF {n.robot_body!r} {n.error or ''}".strip()
        t.add_row(n.server, n.server_name or "?", n.server_version or "?", rejected, status)
        parts.append(t)
        t = Table(title="rigid bodies", title_justify="left")
        for name in ("body", "robot", "frames", "rate Hz", "last x m", "last y m", "last heading deg"):
            t.add_column(name)
        for name, b in sorted(n.bodies.items()):
            x, y, h = (f"{b.last[0]:.3f}", f"{b.last[1]:.3f}", f"{math.degrees(b.last[2]):.1f}") if b.last else "---"
            t.add_row(name, "yes" if name == n.robot_body else "", str(b.frames), _fmt(b.rate_hz), x, y, h)
        parts.append(t)
    return Group(*parts)


def run_probe(hardware: Hardware, calibration: Calibration | None, seconds: float, only: list[str] | None,
              sim: bool, out: TextIO = sys.stdout) -> ProbeResult:  # fmt: skip
    """``hilloc probe``: the devices of ``hardware``, or with ``sim`` the emulated lab
    (lidars at ``calibration``'s poses)."""
    emulators: list = []
    detector = None
    if sim:
        from hilloc.live.service import SIM_BEARING_NOISE_RAD, SIM_RANGE_NOISE_M, start_emulators

        hardware, emulators = start_emulators(hardware, calibration)
        detector = DetectorConfig(bar_radius_m=hardware.bar_radius_m, bearing_noise_rad=SIM_BEARING_NOISE_RAD,
                                  range_noise_m=SIM_RANGE_NOISE_M)  # fmt: skip
    try:
        return probe(hardware, seconds, set(only) if only else None, detector, out)
    finally:
        for emulator in emulators:
            emulator.close()

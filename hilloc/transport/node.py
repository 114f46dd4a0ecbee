"""``hilloc node lidar|natnet``: one device's reader on the host it is plugged into, publishing
its frames over Zenoh (key expressions: ``hilloc.transport.keys``).

A node publishes the raw-log message of every frame (docs/recording-format.md: one schema
for disk and wire), stamped by its own clock, with its clock id as the sample's attachment;
it answers clock queries on ``hilloc/<lab>/clock/<node>`` with its clock reading and id. It
takes nothing else from the network: no commands, no configuration, and the payload of a
clock query is ignored. The reader underneath survives its device going away, so a node
keeps running through an unplugged lidar; a node killed and started again gets a new clock
id, which tells the service to measure its offset afresh.
"""

from __future__ import annotations

import json
import queue
import signal
import subprocess
import sys
import threading
import time
import uuid
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import TextIO

from hilloc.config import Hardware, TransportConfig
from hilloc.live.recording import detections_message, encode_message, mocap_message, scan_message
from hilloc.transport import keys
from hilloc.transport.zenoh_bus import open_session


class NodeClock:
    """The clock a node stamps with and answers queries from, and an id for this run of it."""

    def __init__(self, clock: Callable[[], float] = time.monotonic) -> None:
        self.clock = clock
        self.clock_id = uuid.uuid4().hex

    def answer(self, query) -> None:
        """Reply with the clock reading; whatever the query carries is ignored."""
        reading = {"clock_s": self.clock(), "clock_id": self.clock_id}
        query.reply(query.key_expr, json.dumps(reading).encode())


def publish(reader, key: str, clock_key: str, to_message, transport: TransportConfig, stop: threading.Event,
            duration_s: float | None = None, out: TextIO | None = None,
            clock: NodeClock | None = None) -> int:  # fmt: skip
    """Start ``reader`` and publish its frames under ``key`` until ``stop`` or ``duration_s``;
    returns how many were published. ``reader``'s clock must be ``clock.clock``."""
    clock = clock or NodeClock()
    session = open_session(transport)
    published = 0
    try:
        queryable = session.declare_queryable(clock_key, clock.answer)
        publisher = session.declare_publisher(key)
        attachment = clock.clock_id.encode()
        if out:
            out.write(f"node: publishing {key} (clock {clock_key}; listen {list(transport.listen)}, "
                      f"connect {list(transport.connect)})\n")  # fmt: skip
            out.flush()
        reader.start()
        start = time.monotonic()
        connected = None
        while not stop.is_set() and (duration_s is None or time.monotonic() - start < duration_s):
            health = reader.health()
            if out and health.connected != connected:
                connected = health.connected
                state = "connected" if connected else f"not connected ({health.last_error or 'waiting'})"
                out.write(f"node: device {state}\n")
                out.flush()
            try:
                frame = reader.frames.get(timeout=0.1)
            except queue.Empty:
                continue
            message = to_message(frame)
            if message is None:
                continue
            publisher.put(encode_message(message), attachment=attachment)
            published += 1
        queryable.undeclare()
        publisher.undeclare()
    finally:
        reader.stop()
        session.close()
    if out:
        out.write(f"node: {published} frames published; device last error: {reader.health().last_error}\n")
    return published


class NodeDetector:
    """``--detect``: a scan to its detections message, on the node; the background is learned
    from the first scans first (nothing is published meanwhile), as the service would."""

    def __init__(self, bar_radius_m: float, background_scans: int = 10) -> None:
        from hilloc.perception.bar_detector import BackgroundModel, DetectorConfig

        self.config = DetectorConfig(bar_radius_m=bar_radius_m)
        self.background = BackgroundModel(self.config.bins)
        self.background_scans = background_scans

    def __call__(self, scan) -> dict | None:
        from hilloc.perception.bar_detector import detect_bars

        if self.background.scans_learned < self.background_scans:
            self.background.learn(scan)
            return None
        return detections_message(scan.lidar_id, scan.t_end_s, detect_bars(scan, self.background, self.config))


def lidar_node(hardware: Hardware, lidar_id: str, transport: TransportConfig, port: str | None = None,
               serial: str | None = None, detect: bool = False, clock: NodeClock | None = None):  # fmt: skip
    """The reader, key and clock key of the node for one configured lidar; ``detect``: publish
    its detections instead of its scans."""
    from hilloc.devices.rplidar.reader import RPLidarReader

    ids = [h.lidar_id for h in hardware.lidars]
    if lidar_id not in ids:
        raise ValueError(f"{hardware.path}: lidars: no lidar {lidar_id!r}; configured: {', '.join(ids)}")
    h = next(h for h in hardware.lidars if h.lidar_id == lidar_id)
    clock = clock or NodeClock()
    reader = RPLidarReader(lidar_id, port or h.port, expected_serial=serial or h.serial, scan_mode=h.scan_mode,
                           timeout_s=1.0, clock=clock.clock)  # fmt: skip
    lab = transport.lab_id
    clock_key = keys.clock_key(lab, f"lidar/{lidar_id}")
    if detect:
        return reader, keys.detections_key(lab, lidar_id), clock_key, NodeDetector(hardware.bar_radius_m), clock
    return reader, keys.scan_key(lab, lidar_id), clock_key, scan_message, clock


def natnet_node(hardware: Hardware, transport: TransportConfig, server: tuple[str, int] | None = None,
                local_address: str | None = None, bodies: tuple[str, ...] = (),
                clock: NodeClock | None = None):  # fmt: skip
    """The reader, key and clock key of the motion-capture node; ``bodies``: the rigid bodies
    to publish (default: the hardware file's robots)."""
    from hilloc.devices.natnet.reader import NatNetReader
    from hilloc.transport.readers import rigid_bodies

    nn = hardware.natnet
    clock = clock or NodeClock()
    reader = NatNetReader(server or (nn.server, nn.command_port), bodies or rigid_bodies(hardware), up_axis=nn.up_axis,
                          local_address=local_address or nn.local_address,
                          multicast_group=None if server else nn.multicast_group, data_port=nn.data_port,
                          clock=clock.clock)  # fmt: skip
    lab = transport.lab_id
    return reader, keys.mocap_key(lab), keys.clock_key(lab, "mocap"), mocap_message, clock


def node_transport(hardware: Hardware, lab_id: str | None, listen: list[str], connect: list[str]) -> TransportConfig:
    """The hardware's ``[transport]`` table with the command line's lab id and endpoints in
    place of its own (either may be missing, not both)."""
    base = hardware.transport
    if base is None and lab_id is None:
        raise ValueError(f"{hardware.path}: transport: missing; give --lab and --connect, or a [transport] table")
    base = base or TransportConfig(lab_id, (), ())
    return replace(base, lab_id=lab_id or base.lab_id, listen=tuple(listen) if listen else base.listen,
                   connect=tuple(connect) if connect else base.connect)  # fmt: skip


def run(node, transport: TransportConfig, duration_s: float | None, out: TextIO | None) -> int:
    """Publish until ``duration_s``, Ctrl-C or SIGTERM (the command line's loop)."""
    reader, key, clock_key, to_message, clock = node
    stop = threading.Event()
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, lambda *_: stop.set())
    try:
        return publish(reader, key, clock_key, to_message, transport, stop, duration_s, out, clock)
    except KeyboardInterrupt:
        return 0


def spawn(kind: str, hardware_path: Path, transport: TransportConfig, *extra: str,
          log: Path | None = None) -> subprocess.Popen:  # fmt: skip
    """``hilloc node KIND`` as a process of its own (the emulated lab, the tests); ``extra``:
    more arguments, e.g. ``("--id", "lidar1", "--port", url)``; its output goes to ``log``."""
    args = [sys.executable, "-m", "hilloc.cli", "node", kind, "--hardware", str(hardware_path),
            "--lab", transport.lab_id]  # fmt: skip
    for endpoint in transport.connect:
        args += ["--connect", endpoint]
    for endpoint in transport.listen:
        args += ["--listen", endpoint]
    if log is None:
        return subprocess.Popen([*args, *extra], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    with open(log, "a") as f:
        return subprocess.Popen([*args, *extra], stdout=f, stderr=subprocess.STDOUT)


def spawn_lab_nodes(hardware: Hardware, transport: TransportConfig, log_dir: Path | None = None,
                    detect: bool = False) -> dict:  # fmt: skip
    """One node process per device of ``hardware`` (whose ports and NatNet server are the
    emulators' addresses), publishing for ``transport.lab_id`` to ``transport``'s endpoints;
    by lidar id (``natnet`` for the motion-capture node)."""
    from hilloc.transport.readers import rigid_bodies

    path = Path(hardware.path).resolve()
    nodes = {}
    for h in hardware.lidars:
        extra = ["--id", h.lidar_id, "--port", h.port] + (["--serial", h.serial] if h.serial else [])
        extra += ["--detect"] if detect else []
        log = log_dir / f"node-{h.lidar_id}.log" if log_dir else None
        nodes[h.lidar_id] = spawn("lidar", path, transport, *extra, log=log)
    nn = hardware.natnet
    extra = ["--server", f"{nn.server}:{nn.command_port}"] + (["--local-address", nn.local_address]
                                                              if nn.local_address else [])  # fmt: skip
    for body in rigid_bodies(hardware):
        extra += ["--body", body]
    nodes["natnet"] = spawn("natnet", path, transport, *extra, log=log_dir / "node-natnet.log" if log_dir else None)
    return nodes

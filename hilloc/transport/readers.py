"""The service's side of the transport: readers fed by Zenoh subscriptions, and the factory
that chooses between them and the local device readers.

A ``RemoteReader`` has the interface of the device readers (``hilloc.devices.threaded``):
a thread, a stop event, a bounded queue of frames (newest kept), health counters. Its
"device" is one node's key: it reports the node connected while samples come within
``node_timeout_s`` and gone after (like an unplugged lidar), and connected again when they
resume. It measures the node's clock offset by queries (``hilloc.transport.clock``), puts
every frame on the local clock and, for scans, records the offset bound in
``LidarScan.time_bound_s`` for the estimator. A sample stamped by a clock id it has not
measured (the node restarted) waits for a fresh measurement: it is refused, counted.

A ``Gatekeeper`` watches ``hilloc/**`` and counts what no reader takes: samples for another
lab id, lidar ids the hardware file does not list, keys outside the scheme.
"""

from __future__ import annotations

import contextlib
import json
import math
import queue
import subprocess
import threading
import time
from collections import Counter
from dataclasses import dataclass, field, replace

import zenoh

from hilloc.config import Hardware, TransportConfig
from hilloc.devices.threaded import DeviceReader
from hilloc.frames import LidarScan, MocapFrame
from hilloc.live.recording import MOCAP_TOPIC, RecordingError, decode_message, detections_topic, scan_topic
from hilloc.perception.bar_detector import BarDetection
from hilloc.transport import keys
from hilloc.transport.clock import ClockExchange, ClockOffset

#: A gap this long (s) in the read loop's own turns is the service not running it (a loaded or
#: paused host), not the node falling silent (as ``hilloc.devices.natnet.reader.STALLED_S``).
STALLED_S = 0.25


@dataclass(frozen=True)
class RemoteHealth:
    """Counters of one node's subscription (a snapshot)."""

    connected: bool = False  # a sample came within node_timeout_s
    frames: int = 0  # frames handed on
    frames_dropped: int = 0  # the queue (or the subscription's inbox) was full
    connects: int = 0
    disconnects: int = 0
    timeouts: int = 0
    refused: int = 0  # undecodable payload, or one naming another device than its key
    unsynchronized: int = 0  # stamped by a clock not (yet) measured, or less certain than allowed
    clock_exchanges: int = 0
    clock_resets: int = 0  # a new clock id, or exchanges that contradict each other
    clock_offset_s: float | None = None  # node minus local clock (the interval's middle)
    clock_bound_s: float | None = None  # half-width of the offset interval
    clock_id: str | None = None
    last_error: str | None = None

    @property
    def scans(self) -> int:
        """What the service reads for a lidar (``RPLidarReader``'s name for ``frames``)."""
        return self.frames


class RemoteReader(DeviceReader):
    """Frames of one node (``kind`` ``lidar``: ``LidarScan``; ``mocap``: ``MocapFrame``) from
    its Zenoh key, on the local clock."""

    def __init__(self, session, transport: TransportConfig, kind: str, device_id: str | None = None,
                 queue_size: int = 8, clock=time.monotonic) -> None:  # fmt: skip
        if kind not in ("lidar", "mocap"):
            raise ValueError(f"kind: expected 'lidar' or 'mocap', got {kind!r}")
        name = f"zenoh-{kind}" + (f"-{device_id}" if device_id else "")
        super().__init__(name, RemoteHealth(), queue_size, reconnect_delay_s=0.2)
        self.session = session
        self.transport = transport
        self.kind = kind
        self.lidar_id = device_id  # the name the live loop reports a lidar by
        lab = transport.lab_id
        self.key = keys.scan_key(lab, device_id) if kind == "lidar" else keys.mocap_key(lab)
        self.clock_key = keys.clock_key(lab, f"lidar/{device_id}" if kind == "lidar" else "mocap")
        self.topic = scan_topic(device_id) if kind == "lidar" else MOCAP_TOPIC
        self.clock = clock
        self.offset = ClockOffset(transport.clock_drift_ppm)
        self._clock_id: str | None = None
        # A lidar's node publishes its scans, or with --detect its detections: both are taken.
        self.detections_key = keys.detections_key(lab, device_id) if kind == "lidar" else None
        self._inbox: queue.Queue[tuple[bool, bytes, str | None]] = queue.Queue(maxsize=max(queue_size, 16))

    def _arrive(self, sample, detections: bool = False) -> None:
        """Zenoh's callback thread: hand the bytes over, never block it."""
        attachment = sample.attachment.to_bytes().decode(errors="replace") if sample.attachment else None
        item = (detections, sample.payload.to_bytes(), attachment)
        try:
            self._inbox.put_nowait(item)
        except queue.Full:
            with contextlib.suppress(queue.Empty):
                self._inbox.get_nowait()
            self._inbox.put_nowait(item)
            self._count(frames_dropped=1)

    def _connect_and_read(self) -> None:
        subscribers = [self.session.declare_subscriber(self.key, self._arrive)]
        if self.detections_key:
            subscribers.append(self.session.declare_subscriber(self.detections_key,
                                                               lambda s: self._arrive(s, detections=True)))  # fmt: skip
        try:
            self._read()
        finally:
            for subscriber in subscribers:
                subscriber.undeclare()

    def _read(self) -> None:
        last_sample = last_turn = self.clock()
        last_sync = -math.inf
        connected = False
        while not self._stop.is_set():
            now = self.clock()
            if now - last_turn > STALLED_S:
                # This loop did not run (a loaded or paused service), the node's samples may be
                # waiting in the inbox: its silence is counted from here, not from before.
                last_sample = now
            if now - last_sync >= self.transport.clock_sync_interval_s:
                last_sync = now
                self._synchronize()  # its own wait (a query's timeout) is not a stall
            waiting_from = self.clock()
            try:
                detections, payload, clock_id = self._inbox.get(timeout=0.05)
            except queue.Empty:
                last_turn = self.clock()
                if last_turn - waiting_from > 0.05 + STALLED_S:
                    last_sample = last_turn  # the wait itself stalled
                if connected and last_turn - last_sample > self.transport.node_timeout_s:
                    connected = False
                    self._count(connected=False, disconnects=1, timeouts=1,
                                last_error=f"{self.key}: no sample for {self.transport.node_timeout_s} s")  # fmt: skip
                continue
            last_sample = last_turn = self.clock()
            if not connected:
                connected = True
                self._count(connected=True, connects=1)
            if clock_id is None or clock_id != self._clock_id:
                self._synchronize()
                last_sync = self.clock()
                if clock_id is None or clock_id != self._clock_id:
                    self._count(unsynchronized=1)
                    continue
            frame = self._decode_detections(payload) if detections else self._decode(payload)
            if frame is not None:
                self._count(frames=1, frames_dropped=int(self._put_newest(frame)))

    def _synchronize(self) -> None:
        """One clock exchange with the node (a query to its clock key)."""
        sent = self.clock()
        try:
            # Every queryable asked, every reply kept: Zenoh's default consolidation keeps one
            # reply per key expression, which would hide a second node answering for this one.
            replies = list(self.session.get(self.clock_key, timeout=0.5, target=zenoh.QueryTarget.ALL,
                                            consolidation=zenoh.ConsolidationMode.NONE))  # fmt: skip
        except Exception as e:  # noqa: BLE001 - a failed query is one missed exchange
            self._count(last_error=f"{self.clock_key}: query failed: {e}")
            return
        received = self.clock()
        answers = [r.ok for r in replies if r.ok is not None and str(r.ok.key_expr) == self.clock_key]
        if len(answers) != 1:
            if len(answers) > 1:
                # Whose samples are whose cannot be told: none is put on the local clock until one
                # node answers alone.
                self._clock_id, self.offset = None, ClockOffset(self.transport.clock_drift_ppm)
                self._count(clock_id=None, clock_offset_s=None, clock_bound_s=None,
                            last_error=f"{self.clock_key}: {len(answers)} nodes answer; expected one")  # fmt: skip
            return
        try:
            reading = json.loads(answers[0].payload.to_bytes())
            remote, clock_id = float(reading["clock_s"]), str(reading["clock_id"])
            exchange = ClockExchange(sent, remote, received)
        except (ValueError, KeyError, TypeError) as e:
            self._count(last_error=f"{self.clock_key}: bad clock answer: {e}")
            return
        if clock_id != self._clock_id:
            if self._clock_id is not None:
                self._count(clock_resets=1)
            self._clock_id = clock_id
            self.offset = ClockOffset(self.transport.clock_drift_ppm)
        if not self.offset.add(exchange):
            # The drift bound or the node's clock broke an assumption: report it, start over.
            self._count(clock_resets=1, last_error=f"{self.clock_key}: clock exchanges contradict each other "
                        f"(drift over {self.transport.clock_drift_ppm} ppm, or the clock jumped); measuring afresh")
            self.offset = ClockOffset(self.transport.clock_drift_ppm)
            self.offset.add(exchange)
        middle = (self.offset.low_s + self.offset.high_s) / 2
        self._count(clock_exchanges=1, clock_offset_s=middle, clock_bound_s=self.offset.bound_s(), clock_id=clock_id)

    def _decode_detections(self, payload: bytes) -> tuple[str, float, list[BarDetection]] | None:
        """A detections message as ``Session.detections`` takes it, each detection's time on
        the local clock with its bound (``BarDetection.time_bound_s``)."""
        try:
            lidar_id, time_s, found = decode_message(detections_topic(self.lidar_id), payload, self.detections_key)
        except RecordingError as e:
            self._count(refused=1, last_error=str(e)[:200])
            return None
        if lidar_id != self.lidar_id:
            self._count(refused=1, last_error=f"{self.detections_key}: detections of lidar {lidar_id!r}")
            return None
        moved = []
        for d in found:
            local = self.offset.to_local(d.time_s)
            if local.bound_s > self.transport.max_clock_bound_s:
                self._count(unsynchronized=1)
                return None
            moved.append(replace(d, time_s=local.time_s, time_bound_s=local.bound_s))
        return lidar_id, self.offset.to_local(time_s).time_s, moved

    def _decode(self, payload: bytes) -> LidarScan | MocapFrame | None:
        try:
            frame = decode_message(self.topic, payload, self.key)
        except RecordingError as e:
            self._count(refused=1, last_error=str(e)[:200])
            return None
        if self.kind == "lidar":
            if frame.lidar_id != self.lidar_id:
                self._count(refused=1, last_error=f"{self.key}: a scan of lidar {frame.lidar_id!r}")
                return None
            end = self.offset.to_local(frame.t_end_s)
            start = self.offset.to_local(frame.t_start_s)
            # The bound grows with the distance to the anchor: taken at the earliest and latest
            # of the stamps (a sample's may lie outside [t_start, t_end]), it holds for every one.
            stamps = frame.sample_times_s
            extremes = (float(stamps.min()), float(stamps.max())) if len(stamps) else ()
            bound = max(end.bound_s, start.bound_s, *(self.offset.to_local(t).bound_s for t in extremes))
            if bound > self.transport.max_clock_bound_s:
                self._count(unsynchronized=1)
                return None
            shift = frame.t_end_s - end.time_s
            return replace(frame, t_start_s=start.time_s, t_end_s=end.time_s,
                           sample_times_s=frame.sample_times_s - shift,
                           time_bound_s=math.nextafter(bound + math.ulp(frame.t_end_s), math.inf))  # fmt: skip
        received = self.offset.to_local(frame.t_received_s)
        if received.bound_s > self.transport.max_clock_bound_s:
            self._count(unsynchronized=1)
            return None
        return replace(frame, t_received_s=received.time_s)


@dataclass
class Gatekeeper:
    """Counts the samples under ``hilloc/**`` that no reader of this lab takes."""

    lab_id: str
    lidar_ids: frozenset[str]
    other_labs: Counter = field(default_factory=Counter)
    unknown_lidars: Counter = field(default_factory=Counter)
    unknown_keys: int = 0
    _lock: threading.Lock = field(default_factory=threading.Lock)

    def __call__(self, sample) -> None:
        key = keys.parse_key(str(sample.key_expr))
        with self._lock:
            if key is None:
                self.unknown_keys += 1
            elif key.lab != self.lab_id:
                self.other_labs[key.lab] += 1
            elif key.kind == "lidar" and key.device not in self.lidar_ids:
                self.unknown_lidars[key.device] += 1

    def lines(self) -> list[str]:
        with self._lock:
            out = []
            if self.other_labs:
                out.append(f"zenoh: refused {sum(self.other_labs.values())} samples for other lab ids "
                           f"{dict(self.other_labs)} (this lab: {self.lab_id!r})")  # fmt: skip
            if self.unknown_lidars:
                out.append(f"zenoh: refused {sum(self.unknown_lidars.values())} samples of lidars not in the "
                           f"hardware file {dict(self.unknown_lidars)}")  # fmt: skip
            if self.unknown_keys:
                out.append(f"zenoh: ignored {self.unknown_keys} samples under hilloc/ outside its key scheme")
            return out


@dataclass
class Readers:
    """The readers a live run takes frames from, and what has to be closed after them."""

    lidars: list
    natnet: DeviceReader
    session: object | None = None
    gatekeeper: Gatekeeper | None = None
    nodes: dict = field(default_factory=dict)  # node processes started for the emulated lab, by device
    _closers: list = field(default_factory=list)
    _restarts: list = field(default_factory=list)

    def unplug(self, lidar_id: str, duration_s: float) -> bool:
        """Emulated lab over Zenoh: kill ``lidar_id``'s node (SIGKILL, no goodbye) and start
        it again ``duration_s`` later; False when there is no such node (local readers)."""
        process = self.nodes.get(lidar_id)
        if process is None:
            return False
        process.kill()
        process.wait(timeout=5)

        def restart() -> None:
            self.nodes[lidar_id] = subprocess.Popen(process.args, stdout=subprocess.DEVNULL,
                                                    stderr=subprocess.DEVNULL)  # fmt: skip

        timer = threading.Timer(duration_s, restart)
        timer.start()
        self._restarts.append(timer)
        return True

    def stop(self) -> None:
        for reader in [*self.lidars, self.natnet]:
            reader.stop()
        for close in self._closers:
            with contextlib.suppress(Exception):
                close()
        for timer in self._restarts:
            timer.cancel()
            timer.join()
        for process in self.nodes.values():
            process.terminate()
        for process in self.nodes.values():
            try:
                process.wait(timeout=5)
            except Exception:  # noqa: BLE001 - a node that does not stop in time is killed
                process.kill()
        if self.session is not None:
            self.session.close()

    def lines(self) -> list[str]:
        """What the summary says about the transport (nothing for local devices)."""
        if self.session is None:
            return []
        out = []
        for r in [*self.lidars, self.natnet]:
            h = r.health()
            bound = "unknown" if h.clock_bound_s is None else f"{h.clock_bound_s * 1e3:.3f} ms"
            out.append(f"zenoh {r.key}: {h.frames} frames, {h.connects} connects, {h.disconnects} disconnects, "
                       f"{h.refused} refused, {h.unsynchronized} unsynchronized, {h.frames_dropped} dropped; "
                       f"clock bound {bound} after {h.clock_exchanges} exchanges, {h.clock_resets} resets")  # fmt: skip
        return out + (self.gatekeeper.lines() if self.gatekeeper else [])


def open_readers(hardware: Hardware, transport: str = "usb", transport_config: TransportConfig | None = None,
                 sim_nodes: bool = False, clock=time.monotonic, sectors: bool = False) -> Readers:  # fmt: skip
    """Started readers for every configured device: the local devices (``usb``) or the
    subscriptions to their nodes (``zenoh``, with ``transport_config`` or the hardware's
    ``[transport]`` table). ``sim_nodes`` (with ``zenoh``): the devices are emulators on this
    machine; start a node process for each, all on loopback (``SIM_LAB_ID``). ``sectors``: the
    local lidars hand over each read's samples as they arrive (``RPLidarReader``)."""
    if transport == "usb":
        from hilloc.devices.natnet.reader import NatNetReader
        from hilloc.devices.rplidar.reader import RPLidarReader

        lidars = [
            RPLidarReader(h.lidar_id, h.port, expected_serial=h.serial, scan_mode=h.scan_mode, timeout_s=1.0,
                          sectors=sectors).start()  # fmt: skip
            for h in hardware.lidars
        ]
        natnet = NatNetReader(
            (hardware.natnet.server, hardware.natnet.command_port), rigid_bodies(hardware),
            up_axis=hardware.natnet.up_axis, local_address=hardware.natnet.local_address,
            multicast_group=hardware.natnet.multicast_group, data_port=hardware.natnet.data_port,
        ).start()  # fmt: skip
        return Readers(lidars, natnet)
    if transport != "zenoh":
        raise ValueError(f"transport: expected 'usb' or 'zenoh', got {transport!r}")
    from hilloc.transport.zenoh_bus import open_session

    config = transport_config or hardware.transport
    nodes = {}
    if sim_nodes:
        from hilloc.transport.node import spawn_lab_nodes
        from hilloc.transport.zenoh_bus import free_loopback_endpoint

        kept = config is not None and config.listen and config.listen[0].startswith(LOOPBACK)
        config = sim_transport(config.listen[0] if kept else free_loopback_endpoint(), config)
        nodes = spawn_lab_nodes(hardware, replace(config, listen=(), connect=config.listen))
    if config is None:
        raise ValueError(f"{hardware.path}: transport: missing; --transport zenoh needs a [transport] table")
    session = open_session(config)
    gatekeeper = Gatekeeper(config.lab_id, frozenset(h.lidar_id for h in hardware.lidars))
    watcher = session.declare_subscriber(f"{keys.ROOT}/**", gatekeeper)
    lidars = [RemoteReader(session, config, "lidar", h.lidar_id, clock=clock).start() for h in hardware.lidars]
    natnet = RemoteReader(session, config, "mocap", queue_size=256, clock=clock).start()
    return Readers(lidars, natnet, session, gatekeeper, nodes, _closers=[watcher.undeclare])


def rigid_bodies(hardware: Hardware) -> tuple[str, ...]:
    """The rigid bodies the ground truth needs: every ``[[robots]]`` one, else ``natnet.robot_body``."""
    return tuple(r.name for r in hardware.robots) or (hardware.natnet.robot_body,)


SIM_LAB_ID = "sim"
LOOPBACK = "tcp/127.0.0.1:"


def sim_transport(endpoint: str, base: TransportConfig | None = None) -> TransportConfig:
    """The emulated lab's transport: lab id ``sim``, the service listens on ``endpoint``
    (loopback: the hardware table's first ``listen`` if that is ``tcp/127.0.0.1:PORT``, else a
    free port), scouting off; clock settings from ``base`` (the hardware's table) if any."""
    base = base or TransportConfig(SIM_LAB_ID, (), ())
    return replace(base, lab_id=SIM_LAB_ID, listen=(endpoint,), connect=(), multicast_scouting=False)

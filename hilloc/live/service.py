"""The live service (imperative shell): readers -> pipeline -> sinks, and offline replay.

Threads and queues: every reader has its own thread and bounded queue (newest kept);
the estimator runs in the calling thread and hands results to two sink threads, the raw
recorder and Rerun, each behind a bounded queue. A slow viewer or disk drops sink
messages (counted, shown in the summary), never stalls acquisition or estimation.

``--sim``: the same code against the emulators of ``hilloc.devices`` (three RPLidar
A1M8 on socket:// URLs, one Motive on UDP) watching one shared ``Scene``.
"""

from __future__ import annotations

import bisect
import math
import queue
import re
import signal
import threading
import time
from collections import deque
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from hilloc.config import Calibration, Hardware, load_calibration, load_hardware
from hilloc.devices.frames import LidarScan, MocapFrame
from hilloc.devices.natnet.emulator import EmulatedBody, NatNetEmulator
from hilloc.devices.natnet.reader import NatNetReader
from hilloc.devices.rplidar.emulator import RPLidarEmulator
from hilloc.devices.rplidar.reader import RPLidarReader
from hilloc.live.pipeline import LabPipeline, StepResult, containment
from hilloc.live.recording import CONFIG_TOPIC, MOCAP_TOPIC, ReadReport, RecordingWriter, read_recording
from hilloc.live.status import StatusLine, name_lidars
from hilloc.perception.bar_detector import DetectorConfig
from hilloc.simulation.scene import Scene
from hilloc.simulation.world import Pose2D

#: Per-sample noise of the emulated lidars: an A1's order of magnitude, not the paper's
#: detection-level bounds (which the calibration file carries for the estimator).
SIM_BEARING_NOISE_RAD = math.radians(1.0)
SIM_RANGE_NOISE_M = 0.02
#: The emulators' truth logs are for tests; a long --sim run keeps only the newest samples.
SIM_TRUTH_LOG_LENGTH = 4096
LATENCIES_KEPT = 100_000
#: A step whose ground truth has not come this long after it is left unchecked (no OptiTrack).
CHECK_WAIT_S = 5.0
#: Raw logs are split into parts of at most this size (a new part starts with the config).
LOG_PART_BYTES = 512 * 2**20


@dataclass
class Summary:
    """What a run did, printed at the end and returned for tests."""

    steps: int = 0
    checked: int = 0
    marker_contained: int = 0
    body_contained: int = 0
    reinitializations: int = 0
    late_updates: int = 0
    too_late: int = 0
    unchecked: int = 0
    sink_drops: dict[str, int] = field(default_factory=dict)
    #: the newest LATENCIES_KEPT latencies (a long run would otherwise grow without bound)
    latencies_s: deque[float] = field(default_factory=lambda: deque(maxlen=LATENCIES_KEPT))
    reader_errors: dict[str, str | None] = field(default_factory=dict)
    rrd_path: Path | None = None
    rrd_parts: list[Path] = field(default_factory=list)
    log_path: Path | None = None
    log_parts: list[Path] = field(default_factory=list)
    viewer_warning: str | None = None
    interrupted: str | None = None  # "SIGTERM", "Ctrl-C" when the run was stopped early

    def lines(self) -> list[str]:
        lat = np.array(self.latencies_s) * 1000 if self.latencies_s else np.array([math.nan])
        parts = self.log_parts or ([self.log_path] if self.log_path else [])
        raw = f"raw log {parts[0] if parts else None}" + (
            f" (+ {len(parts) - 1} more parts, to {parts[-1].name})" if len(parts) > 1 else "")
        rrd = f"recording {self.rrd_path}" if self.rrd_path else "no .rrd recording"
        if len(self.rrd_parts) > 1:
            rrd += f" (+ {len(self.rrd_parts) - 1} more parts, to {self.rrd_parts[-1].name})"
        return ([f"stopped by {self.interrupted}"] if self.interrupted else []) + [
            f"steps {self.steps}; checked against OptiTrack {self.checked}: marker inside {self.marker_contained}, "
            f"robot disk inside {self.body_contained}",
            f"empty-set re-initialisations {self.reinitializations}; late detections folded in {self.late_updates}, "
            f"too late {self.too_late}; sink drops {self.sink_drops}",
            f"latency scan complete -> sets logged: median {np.median(lat):.1f} ms, "
            f"p99 {np.percentile(lat, 99):.1f} ms",
            f"{rrd}; {raw}",
        ] + [f"{reader}: last error: {error}" for reader, error in self.reader_errors.items() if error] + (
            [f"viewer: {self.viewer_warning}"] if self.viewer_warning else [])


class _Worker:
    """A sink behind a bounded queue in its own thread; drops (and counts) when full, or
    with ``wait`` (offline: replay) waits for room, so nothing is dropped."""

    def __init__(self, name: str, handle, size: int, wait: bool = False) -> None:
        self.queue: queue.Queue = queue.Queue(maxsize=size)
        self.handle = handle
        self.wait = wait
        self.dropped = 0
        self.error: str | None = None
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def put(self, item) -> None:
        if self.wait:
            self.queue.put(item)
            return
        try:
            self.queue.put_nowait(item)
        except queue.Full:
            self.dropped += 1

    def _run(self) -> None:
        while True:
            item = self.queue.get()
            if item is None:
                return
            try:
                self.handle(*item)
            except Exception as e:  # noqa: BLE001 - a sink failure is reported, never fatal
                self.error = f"{type(e).__name__}: {e}"

    def close(self, timeout_s: float = 30.0) -> None:
        self.queue.put(None)
        self._thread.join(timeout=timeout_s)


class Truth:
    """OptiTrack poses of one rigid body, interpolated to a time (None outside the data)."""

    def __init__(self, body: str, max_gap_s: float = 0.1, keep_s: float = 60.0) -> None:
        self.body = body
        self.max_gap_s = max_gap_s
        self.keep_s = keep_s  # older poses are forgotten (steps are checked within CHECK_WAIT_S)
        self.times: list[float] = []
        self.xy: list[tuple[float, float]] = []

    def add(self, frame: MocapFrame) -> None:
        pose = frame.body(self.body)
        if pose is None or not pose.tracking_valid or (self.times and frame.t_received_s <= self.times[-1]):
            return
        self.times.append(frame.t_received_s)
        self.xy.append((pose.x_m, pose.y_m))
        if self.times[-1] - self.times[0] > 2 * self.keep_s:
            k = bisect.bisect_left(self.times, self.times[-1] - self.keep_s)
            del self.times[:k], self.xy[:k]

    def at(self, t: float) -> tuple[float, float] | None:
        k = bisect.bisect_left(self.times, t)
        if k == 0 or k == len(self.times):
            return None
        t0, t1 = self.times[k - 1], self.times[k]
        if t1 - t0 > self.max_gap_s:
            return None
        w = (t - t0) / (t1 - t0)
        (x0, y0), (x1, y1) = self.xy[k - 1], self.xy[k]
        return (x0 + w * (x1 - x0), y0 + w * (y1 - y0))


def step_message(result: StepResult) -> dict:
    """A step as the raw log keeps it, for replay to compare with (exact floats)."""
    return {
        "step": result.step, "lidar_id": result.lidar_id, "time_s": result.time_s, "ok": result.status.ok,
        "emptied": result.status.emptied, "cause": result.status.cause, "late_by_s": result.late_by_s,
        "reinitialized": result.reinitialized, "marker_set": [list(p) for p in result.state.markers[0].points],
    }  # fmt: skip


class Session:
    """Pipeline + truth + sinks, fed frame by frame (live or replay). ``keep_steps``: keep
    every step's message in ``steps`` (replay compares them; a live run does not keep them).
    ``offline``: the sinks apply back-pressure instead of dropping (replay)."""

    def __init__(
        self,
        hardware: Hardware,
        calibration: Calibration,
        rrd_path: Path,
        session: str,
        recorder: RecordingWriter | SplitRecorder | None,
        viewer: str | None,
        detector: DetectorConfig | None,
        keep_steps: bool = True,
        rrd_part_s: float | None = None,
        offline: bool = False,
        viewer_url: str | None = None,
    ) -> None:
        from hilloc.live.rerun_sink import RRD_PART_S, RerunSink  # rerun is heavy: imported where used

        self.hardware = hardware
        self.pipeline = LabPipeline(hardware, calibration, detector)
        self.truth = Truth(hardware.natnet.robot_body)
        self.rerun = RerunSink(session, rrd_path, hardware, calibration, viewer=viewer, url=viewer_url,
                               part_s=rrd_part_s or RRD_PART_S)  # fmt: skip
        self.summary = Summary(rrd_path=rrd_path if self.rerun.enabled else None,
                               log_path=recorder.path if recorder else None,
                               viewer_warning=self.rerun.warning)  # fmt: skip
        self.viewer_worker = _Worker("rerun-sink", self._log, 512, wait=offline)
        self.recorder = recorder
        self.recorder_worker = _Worker("recorder", self._record, 8192, wait=offline) if recorder else None
        self.keep_steps = keep_steps
        self.steps: list[dict] = []
        self.status: StatusLine | None = None  # where empty-set events are said as they happen
        self._pending: deque[StepResult] = deque()  # steps waiting for ground truth to check
        self._lidar_ids = tuple(h.lidar_id for h in hardware.lidars)

    def _record(self, kind: str, payload) -> None:
        getattr(self.recorder, kind)(*payload)

    def _log(self, kind: str, payload) -> None:
        if kind == "scan":
            self.rerun.scan(payload)
        elif kind == "step":
            result, arrived = payload
            latency = None if arrived is None else time.monotonic() - arrived
            self.rerun.step(result, latency)
            if latency is not None:
                self.summary.latencies_s.append(latency)
        elif kind == "check":
            self.rerun.check(*payload)
        elif kind == "rates":
            self.rerun.rates(*payload)
        elif kind == "event":
            self.rerun.event(*payload)

    def event(self, text: str, level: str = "INFO") -> None:
        """A device or estimator event: on the console (above the status line) and in the viewer."""
        if self.status:
            self.status.message(text)
        self.viewer_worker.put(("event", (text, level, time.monotonic())))

    def mocap(self, frame: MocapFrame) -> None:
        if self.recorder_worker:
            self.recorder_worker.put(("mocap", (frame,)))
        self.truth.add(frame)
        self._resolve_checks()

    def _resolve_checks(self) -> None:
        """Check the steps whose time the ground truth now covers (it may arrive after them)."""
        while self._pending and self.truth.times and self._pending[0].time_s <= self.truth.times[-1]:
            result = self._pending.popleft()
            truth_xy = self.truth.at(result.time_s)
            if truth_xy is None:
                self.summary.unchecked += 1
                continue
            check = containment(result.state, truth_xy, self.hardware.robot_radius_m)
            s = self.summary
            s.checked += 1
            s.marker_contained += check.marker_inside
            s.body_contained += check.body_inside
            self.viewer_worker.put(("check", (result, check, truth_xy)))

    def scan(self, scan: LidarScan, arrived: float | None) -> StepResult | None:
        if self.recorder_worker:
            self.recorder_worker.put(("scan", (scan,)))
        self.viewer_worker.put(("scan", scan))
        result = self.pipeline.process(scan)
        if result is not None:
            self._step(result, arrived)
        return result

    def detections(self, lidar_id: str, _time_s: float, detections) -> StepResult | None:
        result = self.pipeline.fold(lidar_id, detections)
        if result is not None:
            self._step(result, None)
        return result

    def _step(self, result: StepResult, arrived: float | None) -> None:
        if not result.status.ok and self.status:
            cause = name_lidars(f"{result.status.emptied} emptied by {result.status.cause}", self._lidar_ids)
            self.status.message(f"{result.lidar_id}: step {result.step}: {cause}; "
                                "marker set re-initialised to the test field")  # fmt: skip
        message = step_message(result)
        if self.keep_steps:
            self.steps.append(message)
        if self.recorder_worker:
            self.recorder_worker.put(("step", (message, result.time_s)))
        self.summary.steps += 1
        self.viewer_worker.put(("step", (result, arrived)))
        self._pending.append(result)
        while self._pending and result.time_s - self._pending[0].time_s > CHECK_WAIT_S:
            self._pending.popleft()  # no ground truth came for it
            self.summary.unchecked += 1
        self._resolve_checks()

    def close(self) -> Summary:
        """Finish the raw log and the recording; the summary is complete before the viewer's
        flush, which a viewer gone away can only delay (bounded), never prevent."""
        s = self.summary
        s.reinitializations = self.pipeline.reinitializations
        s.late_updates = self.pipeline.late_updates
        s.too_late = self.pipeline.too_late
        if self.recorder_worker:
            self.recorder_worker.close()
        if self.recorder:
            self.recorder.close()
            s.log_parts = list(getattr(self.recorder, "parts", [self.recorder.path]))
        self.viewer_worker.close()
        self.rerun.close()
        s.viewer_warning = self.rerun.warning
        s.rrd_parts = list(self.rerun.parts) if self.rerun.enabled else []
        s.sink_drops = {"rerun": self.viewer_worker.dropped}
        if self.recorder_worker:
            s.sink_drops["recorder"] = self.recorder_worker.dropped
        return s


class SplitRecorder:
    """A raw log split into parts of at most ``part_bytes``: ``<session>.mcap``, then
    ``<session>-002.mcap``, ... Each part starts with the config record, so each one is a
    raw log of its own and ``hilloc replay`` takes them in order."""

    def __init__(self, path: Path, part_bytes: int = LOG_PART_BYTES) -> None:
        self.path = path
        self.part_bytes = part_bytes
        self.parts = [path]
        self._config: tuple | None = None
        self._writer = RecordingWriter(path)

    def config(self, *args) -> None:
        self._config = args
        self._writer.config(*args)

    def _next(self) -> RecordingWriter:
        if self._writer.bytes_written >= self.part_bytes:
            self._writer.close()
            part = self.path.with_name(f"{self.path.stem}-{len(self.parts) + 1:03d}{self.path.suffix}")
            self.parts.append(part)
            self._writer = RecordingWriter(part)
            if self._config:
                self._writer.config(*self._config)
        return self._writer

    def scan(self, scan: LidarScan) -> None:
        self._next().scan(scan)

    def mocap(self, frame: MocapFrame) -> None:
        self._next().mocap(frame)

    def detections(self, *args) -> None:
        self._next().detections(*args)

    def step(self, message: dict, time_s: float) -> None:
        self._next().step(message, time_s)

    def close(self) -> None:
        self._writer.close()


class SessionNameError(ValueError):
    """A --session name that would write outside the recordings folder or over a session."""


def session_paths(recordings: Path, session: str) -> tuple[Path, Path]:
    """The session's .mcap and .rrd; refuses names with a path in them and sessions that exist."""
    if not re.fullmatch(r"[A-Za-z0-9_][A-Za-z0-9_.\-]*", session):
        raise SessionNameError(f"--session {session!r}: expected a plain name (letters, digits, '_', '-', '.'), "
                               f"written as {recordings}/<name>.mcap and .rrd")  # fmt: skip
    mcap, rrd = recordings / f"{session}.mcap", recordings / f"{session}.rrd"
    taken = [p.name for p in (mcap, rrd) if p.exists()]
    if taken:
        raise SessionNameError(f"--session {session!r}: {recordings} already holds {', '.join(taken)}; "
                               "choose another name (or move the old session away)")  # fmt: skip
    return mcap, rrd


class _Stop:
    """SIGTERM (a service manager, `kill`) ends the run as Ctrl-C does: files finished,
    summary printed. Only installable from the main thread; elsewhere a no-op."""

    def __init__(self) -> None:
        self.reason: str | None = None
        self._previous = None

    def __enter__(self) -> _Stop:
        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGTERM, self._handle)
        return self

    def _handle(self, signum, _frame) -> None:
        self.reason = signal.Signals(signum).name

    def __exit__(self, *exc) -> None:
        if self._previous is not None:
            signal.signal(signal.SIGTERM, self._previous)


class _DeviceMonitor:
    """Turns the readers' health into events (connected, lost, cannot open: said once per
    change, within a poll of it happening), per-second rates and the status text."""

    def __init__(self, lidars: list[RPLidarReader], natnet: NatNetReader, session: Session) -> None:
        self.lidars, self.natnet, self.session = lidars, natnet, session
        self._said: dict[str, tuple] = {}
        self._history: deque[tuple[float, dict[str, int]]] = deque()
        self.rate_window_s = 2.0  # rates over the last 2 s: whole scans at 5.5 Hz, not 0/1 per poll
        self.rates: dict[str, float] = {}

    def poll(self, now: float) -> None:
        healths = {r.lidar_id: r.health() for r in self.lidars}
        healths["optitrack"] = self.natnet.health()
        counts = {name: h.scans if name != "optitrack" else h.frames for name, h in healths.items()}
        self._history.append((now, counts))
        while now - self._history[0][0] > self.rate_window_s:
            self._history.popleft()
        then, old = self._history[0]
        if now > then:
            self.rates = {name: (n - old.get(name, 0)) / (now - then) for name, n in counts.items()}
            unit = {"optitrack": "frames_per_s"}
            named = {f"{name}_{unit.get(name, 'scans_per_s')}": rate for name, rate in self.rates.items()}
            self.session.viewer_worker.put(("rates", (now, named)))
        for name, h in healths.items():
            state = (h.connected, None if h.connected else h.last_error)
            if self._said.get(name) == state:
                continue
            previous = self._said.get(name)
            self._said[name] = state
            if h.connected:
                self.session.event(f"{name}: connected" + (f" (serial {h.device_serial})"
                                                           if getattr(h, "device_serial", None) else ""))  # fmt: skip
            elif h.last_error and (previous is None or previous[1] != h.last_error):
                self.session.event(f"{name}: {h.last_error}; retrying in the background", "WARN")

    def text(self, summary: Summary) -> str:
        """e.g. ``lidar1 5.5/s lidar2 DOWN lidar3 5.5/s optitrack 120/s | steps 812, inside 812/790 ...``"""
        parts = []
        for name in [r.lidar_id for r in self.lidars] + ["optitrack"]:
            connected, error = self._said.get(name, (False, None))
            rate = self.rates.get(name)
            state = f"{rate:.1f}/s" if connected and rate is not None else "DOWN" if error else "..."
            parts.append(f"{name} {state}")
        inside = f"{summary.marker_contained}/{summary.checked}" if summary.checked else "-"
        empty = self.session.pipeline.reinitializations
        return f"{' '.join(parts)} | steps {summary.steps}, truth inside {inside}, empty sets {empty}"


def run_live(
    hardware: Hardware,
    calibration: Calibration,
    hardware_text: str,
    calibration_text: str,
    recordings: Path,
    duration_s: float | None,
    session: str | None = None,
    viewer: str | None = None,
    sim: bool = False,
    unplug: tuple[str, float, float] | None = None,
    out=None,
    detector: DetectorConfig | None = None,
    log_part_bytes: int = LOG_PART_BYTES,
    rrd_part_s: float | None = None,
    viewer_url: str | None = None,
) -> Summary:
    """Run the service until ``duration_s`` (or Ctrl-C / SIGTERM). With ``sim``, emulators
    stand in for the devices. ``unplug`` = (lidar id, at s, for s): an emulated lidar goes
    away mid-run. ``out``: where the status line, events and the summary go."""
    session = session or time.strftime("session-%Y%m%d-%H%M%S")
    mcap_path, rrd_path = session_paths(recordings, session)
    emulators: list = []
    detector = detector or DetectorConfig(bar_radius_m=hardware.bar_radius_m)
    if sim:
        hardware, emulators = start_emulators(hardware, calibration, truth_log_length=SIM_TRUTH_LOG_LENGTH)
        detector = DetectorConfig(bar_radius_m=hardware.bar_radius_m, bearing_noise_rad=SIM_BEARING_NOISE_RAD,
                                  range_noise_m=SIM_RANGE_NOISE_M)  # fmt: skip
    recorder = SplitRecorder(mcap_path, log_part_bytes)
    recorder.config(hardware_text, calibration_text, {"session": session, "sim": sim})
    live = Session(hardware, calibration, rrd_path, session, recorder, viewer, detector, keep_steps=False,
                   rrd_part_s=rrd_part_s, viewer_url=viewer_url)  # fmt: skip
    status = StatusLine(out, f"live {session}", total=duration_s, unit=" s")
    live.status = status
    if live.rerun.warning:
        status.message(f"warning: {live.rerun.warning}")
    lidars = [
        RPLidarReader(h.lidar_id, h.port, expected_serial=h.serial, scan_mode=h.scan_mode, timeout_s=1.0).start()
        for h in hardware.lidars
    ]
    natnet = NatNetReader(
        (hardware.natnet.server, hardware.natnet.command_port), (hardware.natnet.robot_body,),
        up_axis=hardware.natnet.up_axis, local_address=hardware.natnet.local_address,
        multicast_group=hardware.natnet.multicast_group,
    ).start()  # fmt: skip
    monitor = _DeviceMonitor(lidars, natnet, live)
    start = time.monotonic()
    unplugged = False
    last_health = start
    with _Stop() as stop:
        try:
            while (duration_s is None or time.monotonic() - start < duration_s) and stop.reason is None:
                busy = False
                while True:
                    try:
                        live.mocap(natnet.frames.get_nowait())
                        busy = True
                    except queue.Empty:
                        break
                for reader in lidars:
                    try:
                        scan = reader.frames.get_nowait()
                    except queue.Empty:
                        continue
                    busy = True
                    live.scan(scan, arrived=scan.t_end_s)
                now = time.monotonic()
                if unplug and not unplugged and now - start >= unplug[1]:
                    emulators[[h.lidar_id for h in hardware.lidars].index(unplug[0])].unplug(unplug[2])
                    unplugged = True
                if now - last_health >= 0.5:
                    last_health = now
                    monitor.poll(now)
                    status.update(now - start, monitor.text(live.summary))
                if not busy:
                    time.sleep(0.002)
        except KeyboardInterrupt:
            stop.reason = "Ctrl-C"
        finally:
            for reader in [*lidars, natnet]:
                reader.stop()
            for emulator in emulators:
                emulator.close()
            status.update(time.monotonic() - start, monitor.text(live.summary))
            status.close()
            summary = live.close()
            summary.interrupted = stop.reason
            summary.reader_errors = {r.lidar_id: r.health().last_error for r in lidars}
            summary.reader_errors["natnet"] = natnet.health().last_error
    if out:
        for line in summary.lines():
            out.write(line + "\n")
    return summary


def start_emulators(hardware: Hardware, calibration: Calibration, rotation_hz: float = 5.5,
                    truth_log_length: int | None = SIM_TRUTH_LOG_LENGTH) -> tuple[Hardware, list]:  # fmt: skip
    """Emulators for every configured device, at the calibrated poses; the hardware with
    their addresses in place of the lab's."""
    scene = Scene(bar_radius_m=hardware.bar_radius_m, robot_radius_m=hardware.robot_radius_m)
    emulators = []
    lidars = []
    for k, h in enumerate(hardware.lidars):
        c = calibration.lidar(h.lidar_id)
        serial = bytes([k + 1]) * 16
        emulator = RPLidarEmulator(scene, Pose2D(c.x_m, c.y_m, c.heading_rad), serial, SIM_BEARING_NOISE_RAD,
                                   SIM_RANGE_NOISE_M, rotation_hz=rotation_hz, seed=k,
                                   truth_log_length=truth_log_length)  # fmt: skip
        url = emulator.start()
        emulators.append(emulator)
        lidars.append(replace(h, port=url, serial=serial.hex().upper()))
    mocap = NatNetEmulator(scene, (EmulatedBody(hardware.natnet.robot_body, 1),), up_axis=hardware.natnet.up_axis,
                           truth_log_length=truth_log_length)
    address, port = mocap.start()
    emulators.append(mocap)
    natnet = replace(
        hardware.natnet, server=address, command_port=port, multicast_group=None, local_address="127.0.0.1"
    )
    return replace(hardware, lidars=tuple(lidars), natnet=natnet), emulators


def _chain_parts(parts: list[Path], report: ReadReport):
    """The messages of a split raw log's parts in order; each later part's own config record
    (a copy of the first's) is skipped."""
    yield from read_recording(parts[0], report)
    for part in parts[1:]:
        messages = read_recording(part, report)
        first = next(messages, None)
        if first is None or first.topic != CONFIG_TOPIC:
            raise ValueError(f"{part}: no config record at its start; not a part of a hilloc raw log")
        yield from messages


def replay(
    log: Path | list[Path], rrd_path: Path, hardware_path: Path | None = None, calibration_path: Path | None = None,
    out=None,
) -> tuple[Summary, list[dict], list[dict], ReadReport]:
    """Run the estimator offline over a raw log (or the parts of a split one, in order) as
    fast as it goes; returns the summary, the steps computed now, the steps the log recorded
    (if any) and the read report."""
    parts = [log] if isinstance(log, Path) else list(log)
    log = parts[0]
    report = ReadReport()
    messages = _chain_parts(parts, report)
    first = next(messages, None)
    if first is None or first.topic != CONFIG_TOPIC:
        raise ValueError(f"{log}: no config record at its start; not a hilloc raw log")
    config = first.payload
    hardware = (
        load_hardware(hardware_path) if hardware_path else load_hardware(f"{log}#hardware", config["hardware_toml"])
    )
    calibration = (
        load_calibration(calibration_path, hardware)
        if calibration_path
        else load_calibration(f"{log}#calibration", hardware, config["calibration_toml"])
    )
    detector = DetectorConfig(bar_radius_m=hardware.bar_radius_m)
    if config.get("sim"):
        detector = DetectorConfig(bar_radius_m=hardware.bar_radius_m, bearing_noise_rad=SIM_BEARING_NOISE_RAD,
                                  range_noise_m=SIM_RANGE_NOISE_M)  # fmt: skip
    session = Session(hardware, calibration, rrd_path, f"replay-{log.stem}", None, None, detector, offline=True)
    recorded: list[dict] = []
    count = 0
    progress = StatusLine(out, f"replay {log.name}" + (f" (+{len(parts) - 1} parts)" if len(parts) > 1 else ""))
    for message in messages:
        count += 1
        if message.topic == MOCAP_TOPIC:
            session.mocap(message.payload)
        elif message.topic.endswith("/scan"):
            session.scan(message.payload, None)
        elif message.topic.endswith("/detections"):
            session.detections(*message.payload)
        elif message.topic == "/estimate/step":
            recorded.append(message.payload)
        if count % 500 == 0:
            progress.update(count, f"messages, {session.summary.steps} steps")
    progress.update(count, f"messages, {session.summary.steps} steps")
    progress.close()
    summary = session.close()
    if out:
        for line in summary.lines():
            out.write(line + "\n")
        if report.error:
            out.write(f"warning: {report.error} ({report.unreadable_bytes} bytes unread)\n")
    return summary, session.steps, recorded, report

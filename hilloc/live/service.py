"""The live service (imperative shell): readers -> pipeline -> sinks, and offline replay.

Threads and queues: every reader has its own thread and bounded queue (newest kept);
the estimator runs in the calling thread and hands results to two sink threads, the raw
recorder and Rerun, each behind a bounded queue. Live, a slow viewer or disk drops sink
messages (counted, shown in the summary), never stalls acquisition or estimation.
Offline (replay), the sinks apply back-pressure instead: nothing is dropped.

Ground truth is cleaned and judged by ``hilloc.evaluation.truth``: a step is *checked*
when the truth decides it (its reachable set between the two truth frames around the
step's time is all inside or all outside the set), *undecided* steps are counted apart.

``--sim``: the same code against the emulators of ``hilloc.devices`` (three RPLidar
A1M8 on socket:// URLs, one Motive on UDP) watching one shared ``Scene``.
"""

from __future__ import annotations

import contextlib
import json
import math
import queue
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections import deque
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from hilloc.config import Calibration, Hardware, load_calibration, load_hardware
from hilloc.devices.natnet.emulator import EmulatedBody, NatNetEmulator
from hilloc.devices.natnet.reader import NatNetReader
from hilloc.devices.rplidar.emulator import RPLidarEmulator
from hilloc.devices.rplidar.reader import RPLidarReader
from hilloc.evaluation.containment import containment
from hilloc.evaluation.truth import INSIDE, OUTSIDE, GroundTruth, judge
from hilloc.frames import LidarScan, MocapFrame, join_sectors
from hilloc.live.pipeline import LabPipeline, StepResult
from hilloc.live.recording import (
    CONFIG_TOPIC,
    MOCAP_TOPIC,
    STEP_TOPIC,
    ReadReport,
    RecordingError,
    RecordingWriter,
    read_recording,
)
from hilloc.live.status import StatusLine, name_lidars
from hilloc.perception.bar_detector import DetectorConfig
from hilloc.simulation.scene import Scene, robot_paths
from hilloc.simulation.world import Pose2D
from hilloc.transport.readers import open_readers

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
    checked: int = 0  # steps the ground truth decides (see hilloc.evaluation.truth)
    marker_contained: int = 0
    body_contained: int = 0
    marker_outside: int = 0  # proven violations
    undecided: int = 0  # truth too sparse around the step to tell
    unchecked: int = 0  # no truth frame on one side of the step
    truth_inconsistent: int = 0  # two truth frames further apart than v_max allows
    truth_lines: list[str] = field(default_factory=list)
    empty_sets: int = 0
    areas_m2: list[float] = field(default_factory=list)
    reinitializations: int = 0
    late_updates: int = 0
    too_late: int = 0
    unchecked: int = 0
    sink_drops: dict[str, int] = field(default_factory=dict)
    #: the newest LATENCIES_KEPT of each (a long run would otherwise grow without bound)
    latencies_s: deque[float] = field(default_factory=lambda: deque(maxlen=LATENCIES_KEPT))
    set_ages_s: deque[float] = field(default_factory=lambda: deque(maxlen=LATENCIES_KEPT))  # newest sample -> sinks
    step_times_s: deque[float] = field(default_factory=lambda: deque(maxlen=LATENCIES_KEPT))  # pipeline time per step
    reader_errors: dict[str, str | None] = field(default_factory=dict)
    rrd_path: Path | None = None
    rrd_parts: list[Path] = field(default_factory=list)
    log_path: Path | None = None
    log_parts: list[Path] = field(default_factory=list)
    viewer_warning: str | None = None
    interrupted: str | None = None  # "SIGTERM", "Ctrl-C" when the run was stopped early
    #: with --estimators: each estimator's figures (hilloc/live/comparison.py) and summary line
    estimators: dict[str, dict] | None = None
    estimator_lines: list[str] = field(default_factory=list)

    def lines(self) -> list[str]:
        out = [
            f"steps {self.steps}; checked against OptiTrack {self.checked}: marker inside {self.marker_contained}, "
            f"robot disk inside {self.body_contained}, marker proven outside {self.marker_outside}",
            f"not checked: {self.undecided} undecided (truth too sparse: the reachable set straddles the set's "
            f"boundary), {self.unchecked} without truth on both sides, {self.truth_inconsistent} where the truth "
            "moved faster than v_max",
            *self.truth_lines,
            f"empty sets {self.empty_sets}, re-initialisations {self.reinitializations}; late detections folded in "
            f"{self.late_updates}, too late {self.too_late}; sink drops {self.sink_drops}",
            *self.estimator_lines,
        ]
        if self.latencies_s:
            lat = np.array(self.latencies_s) * 1000
            out.append(f"latency sector complete -> sets logged: median {np.median(lat):.1f} ms, "
                       f"p99 {np.percentile(lat, 99):.1f} ms")  # fmt: skip
        if self.set_ages_s:
            age, step = _quantiles_ms(self.set_ages_s), _quantiles_ms(self.step_times_s)
            out.append(f"set age newest sample folded in -> sets handed to the sinks: median {age['median']:.1f} ms, "
                       f"p99 {age['p99']:.1f} ms; step median {step['median']:.2f} ms, "
                       f"p99 {step['p99']:.2f} ms")  # fmt: skip
        parts = self.log_parts or ([self.log_path] if self.log_path else [])
        rrd = f"recording {self.rrd_path}" if self.rrd_path else "no .rrd recording"
        if len(self.rrd_parts) > 1:
            rrd += f" (+ {len(self.rrd_parts) - 1} more parts, to {self.rrd_parts[-1].name})"
        if parts:  # (replay without --out-log writes no raw log: nothing to say)
            rrd += f"; raw log {parts[0]}" + (
                f" (+ {len(parts) - 1} more parts, to {parts[-1].name})" if len(parts) > 1 else "")
        out.append(rrd)
        return ([f"stopped by {self.interrupted}"] if self.interrupted else []) + out + [
            f"{reader}: last error: {error}" for reader, error in self.reader_errors.items() if error] + (
            [f"viewer: {self.viewer_warning}"] if self.viewer_warning else [])

    def as_json(self) -> dict:
        """The replay summary contract (issue 10): exactly these keys."""
        areas = np.array(self.areas_m2) if self.areas_m2 else np.array([math.nan])
        return {
            "steps": self.steps, "checked": self.checked, "contained": self.marker_contained,
            "body_contained": self.body_contained, "empty_sets": self.empty_sets,
            "reinitializations": self.reinitializations, "late_folded": self.late_updates,
            "too_late": self.too_late,
            "area_m2": {"mean": _number(np.mean(areas)), "median": _number(np.median(areas)),
                        "p95": _number(np.percentile(areas, 95))},
            "dropped": dict(self.sink_drops),
            **({"estimators": self.estimators} if self.estimators is not None else {}),
        }  # fmt: skip

    def live_json(self) -> dict:
        """The live summary contract (issue 14): exactly these keys; those shared with the
        replay summary are computed by ``as_json``."""
        shared = self.as_json()
        return {
            "steps": shared["steps"], "checked": shared["checked"], "contained": shared["contained"],
            "set_age_ms": _quantiles_ms(self.set_ages_s), "step_ms": _quantiles_ms(self.step_times_s),
            "dropped": shared["dropped"],
            **({"estimators": self.estimators} if self.estimators is not None else {}),
        }  # fmt: skip


def _quantiles_ms(seconds: list[float]) -> dict[str, float | None]:
    """Median and p99 in milliseconds (null without values)."""
    if not seconds:
        return {"median": None, "p99": None}
    ms = np.array(seconds) * 1000
    return {"median": float(np.median(ms)), "p99": float(np.percentile(ms, 99))}


def _number(value: float) -> float | None:
    """JSON has no NaN: no value is null."""
    return float(value) if math.isfinite(value) else None


class _Worker:
    """A sink behind a bounded queue in its own thread. Live it drops (and counts) when full;
    with ``back_pressure`` (offline) ``put`` waits for room instead."""

    def __init__(self, name: str, handle, size: int, back_pressure: bool = False) -> None:
        self.queue: queue.Queue = queue.Queue(maxsize=size)
        self.handle = handle
        self.back_pressure = back_pressure
        self.dropped = 0
        self.error: str | None = None
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def put(self, item) -> None:
        if self.back_pressure:
            while self._thread.is_alive():
                try:
                    self.queue.put(item, timeout=0.5)
                    return
                except queue.Full:
                    continue
            self.dropped += 1  # the sink thread is gone: nothing can take it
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
    ``offline``: the sinks apply back-pressure instead of dropping (replay). ``estimators``:
    run these side by side on the pipeline's detections (``hilloc.live.comparison``)."""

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
        estimators: tuple[str, ...] | None = None,
    ) -> None:
        from hilloc.live.rerun_sink import RRD_PART_S, RerunSink  # rerun is heavy: imported where used

        self.hardware = hardware
        self.max_speed_mps = calibration.max_speed_mps
        self.pipeline = LabPipeline(hardware, calibration, detector)
        self.truth = GroundTruth(hardware.natnet.robot_body)
        self.estimators = estimators
        self.side = self._side_estimators(estimators, hardware, calibration) if estimators else None
        self.rerun = RerunSink(session, rrd_path, hardware, calibration, viewer=viewer, url=viewer_url,
                               part_s=rrd_part_s or RRD_PART_S, estimators=estimators or ())  # fmt: skip
        self.summary = Summary(rrd_path=rrd_path if self.rerun.enabled else None,
                               log_path=recorder.path if recorder else None,
                               viewer_warning=self.rerun.warning)  # fmt: skip
        self.viewer_worker = _Worker("rerun-sink", self._log, 512, back_pressure=offline)
        self.recorder = recorder
        self.recorder_worker = _Worker("recorder", self._record, 8192, back_pressure=offline) if recorder else None
        self.keep_steps = keep_steps
        self.steps: list[dict] = []
        self.live = not offline  # set ages are measured live only (replay runs on another clock)
        self._sectors: dict[str, list[LidarScan]] = {}  # a revolution's sectors so far, for the viewer
        self.status: StatusLine | None = None  # where empty-set events are said as they happen
        self.console = None  # a text stream to report empty-set events on, as they happen
        self._pending: deque[StepResult] = deque()  # steps waiting for ground truth to check
        self._lidar_ids = tuple(h.lidar_id for h in hardware.lidars)

    def _side_estimators(self, names: tuple[str, ...], hardware: Hardware, calibration: Calibration):
        """The other estimators, fed every batch the pipeline folds; the polytope's steps timed."""
        from hilloc.live.comparison import SideEstimators, TimedLocalizer

        side = SideEstimators(names, hardware, calibration, self.pipeline.max_lag_s)
        self.pipeline.fold_listeners.append(side.collect)
        self.pipeline.localizer = TimedLocalizer(self.pipeline.localizer)
        self._polytope_step_s: deque[float] = deque(maxlen=LATENCIES_KEPT)
        return side

    def _side_step(self, result: StepResult) -> None:
        self._polytope_step_s.append(self.pipeline.localizer.take_s())
        steps = self.side.run(result.step)
        if steps:
            self.viewer_worker.put(("side", (result, steps, self._polytope_step_s[-1])))

    def _judge_side(self, result: StepResult, truth: GroundTruth | None) -> None:
        for step, verdict in self.side.judge(result.step, truth, self.max_speed_mps):
            self.viewer_worker.put(("side_check", (result, step, verdict == INSIDE)))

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
        elif kind == "side":
            self.rerun.side_step(*payload)
        elif kind == "side_check":
            self.rerun.side_check(*payload)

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

    def _resolve_checks(self, final: bool = False) -> None:
        """Judge the steps whose time the ground truth now covers (it may arrive after them);
        ``final``: no more truth comes, the rest are unchecked."""
        s = self.summary
        while self._pending and (final or (self.truth.latest_s is not None
                                           and self._pending[0].time_s <= self.truth.latest_s)):  # fmt: skip
            result = self._pending.popleft()
            if self.side:
                self._judge_side(result, self.truth)
            state = result.state
            verdict = judge(self.truth, result.time_s, state.markers[0], state.body, self.hardware.robot_radius_m,
                            self.max_speed_mps)  # fmt: skip
            if verdict is None:
                s.unchecked += 1
                continue
            if not verdict.consistent:
                s.truth_inconsistent += 1
                continue
            if not verdict.decided:
                s.undecided += 1
                continue
            s.checked += 1
            s.marker_contained += verdict.marker == INSIDE
            s.marker_outside += verdict.marker == OUTSIDE
            s.body_contained += verdict.body == INSIDE
            shown = containment(state, verdict.truth_xy, self.hardware.robot_radius_m)
            shown = replace(shown, marker_inside=verdict.marker == INSIDE, body_inside=verdict.body == INSIDE)
            self.viewer_worker.put(("check", (result, shown, verdict.truth_xy)))

    def scan(self, scan: LidarScan, arrived: float | None) -> StepResult | None:
        """A whole revolution or a sector of one, folded in sector-wise (``LabPipeline.stream``)."""
        if self.recorder_worker:
            self.recorder_worker.put(("scan", (scan,)))
        revolution = self._revolution(scan)
        if revolution is not None:
            self.viewer_worker.put(("scan", revolution))
        t0 = time.perf_counter()
        result = self.pipeline.stream(scan)
        if result is not None:
            self.summary.step_times_s.append(time.perf_counter() - t0)
            self._step(result, arrived)
        return result

    def _revolution(self, scan: LidarScan) -> LidarScan | None:
        """The whole revolution once its last sector is in (the viewer draws revolutions)."""
        parts = self._sectors.setdefault(scan.lidar_id, [])
        parts.append(scan)
        if not scan.ends_revolution:
            return None
        self._sectors[scan.lidar_id] = []
        return join_sectors(parts)

    def detections(self, lidar_id: str, time_s: float, detections) -> StepResult | None:
        if self.recorder_worker:
            self.recorder_worker.put(("detections", (lidar_id, time_s, detections)))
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
        self.summary.empty_sets += not result.status.ok
        self.summary.areas_m2.append(result.state.markers[0].area)
        self.viewer_worker.put(("step", (result, arrived)))
        if self.live:  # handed to both sinks: the set's age, from its newest sample on the host clock
            offset = self.pipeline.calibration.lidar(result.lidar_id).clock_offset_s
            self.summary.set_ages_s.append(time.monotonic() - (result.newest_sample_s + offset))
        if self.side:  # after the polytope's sets went to the sinks: the others do not delay them
            self._side_step(result)
        self._pending.append(result)
        while self._pending and result.time_s - self._pending[0].time_s > CHECK_WAIT_S:
            unchecked = self._pending.popleft()  # no ground truth came for it
            self.summary.unchecked += 1
            if self.side:
                self._judge_side(unchecked, None)
        self._resolve_checks()

    def close(self) -> Summary:
        """Finish the raw log and the recording; the summary is complete before the viewer's
        flush, which a viewer gone away can only delay (bounded), never prevent."""
        s = self.summary
        self._resolve_checks(final=True)
        s.truth_lines = self.truth.counts.lines(self.hardware.natnet.robot_body)
        s.reinitializations = self.pipeline.reinitializations
        s.late_updates = self.pipeline.late_updates
        s.too_late = self.pipeline.too_late
        if self.estimators:
            self._summarize_estimators(s)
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


    def _summarize_estimators(self, s: Summary) -> None:
        """Each estimator's figures, in the order given; the polytope's from the pipeline's."""
        from hilloc.live.comparison import Tally

        polytope = Tally(steps=s.steps, checked=s.checked, contained=s.marker_contained, outside=s.marker_outside,
                         undecided=s.undecided, faults=s.empty_sets)  # fmt: skip
        polytope.areas_m2.extend(s.areas_m2)
        polytope.step_times_s.extend(self._polytope_step_s)
        tallies = {**self.side.tallies, "polytope": polytope}
        s.estimators = {name: tallies[name].as_json() for name in self.estimators}
        s.estimator_lines = [tallies[name].line(name) for name in self.estimators]


def session_type(hardware: Hardware) -> type[Session]:
    """``Session``, or with ``[[robots]]`` the several robots' one (hilloc/live/multi_robot.py)."""
    if not hardware.robots:
        return Session
    from hilloc.live.multi_robot import MultiRobotSession

    return MultiRobotSession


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
        others = ""
        if self.session.side:  # e.g. "; ellipsoid 790/790, ekf 612/790"
            others = "".join(f"; {name} {t.contained}/{t.checked}" for name, t in self.session.side.tallies.items())
        return f"{' '.join(parts)} | steps {summary.steps}, truth inside {inside}, empty sets {empty}{others}"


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
    transport: str = "usb",
    summary_json: Path | None = None,
    sim_rotation_hz: float = 5.5,
    log_part_bytes: int = LOG_PART_BYTES,
    rrd_part_s: float | None = None,
    viewer_url: str | None = None,
    estimators: tuple[str, ...] | None = None,
) -> Summary:
    """Run the service until ``duration_s`` (or Ctrl-C / SIGTERM). With ``sim``, emulators
    stand in for the devices, in a process of their own (``EmulatorProcess``). ``unplug`` =
    (lidar id, at s, for s): an emulated lidar goes away mid-run. ``transport`` ``zenoh``:
    subscribe to the devices' nodes (with ``sim``, started here). ``summary_json``:
    ``Summary.live_json``; ``sim_rotation_hz``: the emulated lidars' rotation rate (an A1
    turns at 5.5-10 Hz). ``out``: where the status line, events and the summary go.
    ``estimators``: the estimators to run side by side (``hilloc.live.comparison``)."""
    check_estimators(hardware, estimators)
    session = session or time.strftime("session-%Y%m%d-%H%M%S")
    mcap_path, rrd_path = session_paths(recordings, session)
    emulators: EmulatorProcess | None = None
    detector = detector or DetectorConfig(bar_radius_m=hardware.bar_radius_m)
    if sim:
        emulators = EmulatorProcess(hardware_text, calibration_text, sim_rotation_hz)
        hardware = emulators.hardware(hardware)
        detector = DetectorConfig(bar_radius_m=hardware.bar_radius_m, bearing_noise_rad=SIM_BEARING_NOISE_RAD,
                                  range_noise_m=SIM_RANGE_NOISE_M)  # fmt: skip
    recorder = SplitRecorder(mcap_path, log_part_bytes)
    recorder.config(hardware_text, calibration_text, {"session": session, "sim": sim})
    live = session_type(hardware)(hardware, calibration, rrd_path, session, recorder, viewer, detector,
                                  keep_steps=False, rrd_part_s=rrd_part_s, viewer_url=viewer_url,
                                  estimators=estimators)  # fmt: skip
    status = StatusLine(out, f"live {session}", total=duration_s, unit=" s")
    live.status = status
    if live.rerun.warning:
        status.message(f"warning: {live.rerun.warning}")
    # USB devices (lidars streaming sectors as they arrive) or their Zenoh nodes
    readers = open_readers(hardware, transport, sim_nodes=sim, sectors=True)
    lidars, natnet = readers.lidars, readers.natnet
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
                    if isinstance(scan, LidarScan):
                        live.scan(scan, arrived=scan.t_end_s)
                    else:  # (lidar id, time, detections) from a `hilloc node lidar --detect`
                        live.detections(*scan)
                now = time.monotonic()
                if unplug and not unplugged and now - start >= unplug[1]:
                    if not readers.unplug(unplug[0], unplug[2]):  # over Zenoh: its node is killed instead
                        emulators.unplug(unplug[0], unplug[2])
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
            readers.stop()
            if emulators:
                emulators.close()
            status.update(time.monotonic() - start, monitor.text(live.summary))
            status.close()
            summary = live.close()
            summary.interrupted = stop.reason
            summary.reader_errors = {r.lidar_id: r.health().last_error for r in lidars}
            summary.reader_errors["natnet"] = natnet.health().last_error
    if summary_json is not None:
        Path(summary_json).parent.mkdir(parents=True, exist_ok=True)
        Path(summary_json).write_text(json.dumps(summary.live_json(), indent=2) + "\n")
    if out:
        for line in summary.lines() + readers.lines():
            out.write(line + "\n")
    return summary


class EmulatorProcess:
    """The emulated lab (``hilloc.simulation.emulated_lab``) in a child process, so that its
    threads never share the service's interpreter; it stops when its standard input closes."""

    def __init__(self, hardware_text: str, calibration_text: str, rotation_hz: float = 5.5) -> None:
        self._dir = tempfile.TemporaryDirectory(prefix="hilloc-sim-")
        paths = [Path(self._dir.name) / name for name in ("hardware.toml", "calibration.toml")]
        for path, text in zip(paths, (hardware_text, calibration_text), strict=True):
            path.write_text(text)
        self._process = subprocess.Popen(
            [sys.executable, "-m", "hilloc.simulation.emulated_lab", "--hardware", str(paths[0]),
             "--calibration", str(paths[1]), "--rotation-hz", str(rotation_hz)],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
        )  # fmt: skip
        line = self._process.stdout.readline()
        if not line:
            self.close()
            raise RuntimeError("the emulated lab did not start (see its error above)")
        self.where = json.loads(line)

    def hardware(self, hardware: Hardware) -> Hardware:
        """The hardware with the emulators' addresses in place of the lab's."""
        lidars = tuple(replace(h, port=self.where["lidars"][h.lidar_id], serial=self.where["serials"][h.lidar_id])
                       for h in hardware.lidars)  # fmt: skip
        host, port = self.where["natnet"]
        natnet = replace(hardware.natnet, server=host, command_port=port, multicast_group=None,
                         local_address="127.0.0.1")  # fmt: skip
        return replace(hardware, lidars=lidars, natnet=natnet)

    def unplug(self, lidar_id: str, duration_s: float) -> None:
        self._process.stdin.write(f"unplug {lidar_id} {duration_s}\n")
        self._process.stdin.flush()

    def close(self, timeout_s: float = 10.0) -> None:
        with contextlib.suppress(OSError):
            self._process.stdin.close()
        try:
            self._process.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self._process.kill()
            self._process.wait()
        self._dir.cleanup()


def start_emulators(hardware: Hardware, calibration: Calibration, rotation_hz: float = 5.5,
                    truth_log_length: int | None = SIM_TRUTH_LOG_LENGTH) -> tuple[Hardware, list]:  # fmt: skip
    """Emulators for every configured device, at the calibrated poses; the hardware with
    their addresses in place of the lab's."""
    scene = Scene(bar_radius_m=hardware.bar_radius_m, robot_radius_m=hardware.robot_radius_m)
    if hardware.robots:  # several robots: each in its region, each a rigid body of its own
        paths = robot_paths(len(hardware.robots))
        scene = replace(scene, robot=paths[0], others=paths[1:])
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
    bodies = tuple(EmulatedBody(r.name, k + 1, robot=k) for k, r in enumerate(hardware.robots))
    mocap = NatNetEmulator(scene, bodies or (EmulatedBody(hardware.natnet.robot_body, 1),),
                           up_axis=hardware.natnet.up_axis, truth_log_length=truth_log_length)  # fmt: skip
    address, port = mocap.start()
    emulators.append(mocap)
    natnet = replace(
        hardware.natnet, server=address, command_port=port, multicast_group=None, local_address="127.0.0.1"
    )
    return replace(hardware, lidars=tuple(lidars), natnet=natnet), emulators


def check_estimators(hardware: Hardware, estimators: tuple[str, ...] | None, where: str = "") -> None:
    """Side-by-side estimators need the one-robot pipeline (several robots: latent correspondence)."""
    if estimators and hardware.robots:
        raise ValueError(f"{where}--estimators: only with one robot; this hardware lists {len(hardware.robots)} "
                         "[[robots]] (the ellipsoidal filter and the EKF have no data association)")  # fmt: skip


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
    out=None, out_log: Path | None = None, summary_json: Path | None = None,
    estimators: tuple[str, ...] | None = None,
) -> tuple[Summary, list[dict], list[dict], ReadReport]:
    """Run the estimator offline over a raw log (or the parts of a split one, in order) as
    fast as it goes, in file order; returns the summary, the steps computed now, the steps the
    log recorded (if any) and the read report. ``out_log``: a raw log of the input's channels
    and the recomputed ``/estimate/step``; ``summary_json``: ``Summary.as_json``;
    ``estimators``: as ``run_live``'s. Offline, no sink drops anything."""
    parts = [log] if isinstance(log, Path) else list(log)
    log = parts[0]
    report = ReadReport()
    messages = _chain_parts(parts, report)
    first = next(messages, None)
    if first is None or first.topic != CONFIG_TOPIC:
        raise RecordingError(f"{log}: byte 8: the first message is not on {CONFIG_TOPIC}; not a hilloc raw log")
    config = first.payload
    hardware_text = Path(hardware_path).read_text() if hardware_path else config["hardware_toml"]
    calibration_text = Path(calibration_path).read_text() if calibration_path else config["calibration_toml"]
    hardware = load_hardware(hardware_path or f"{log}#hardware", hardware_text)
    calibration = load_calibration(calibration_path or f"{log}#calibration", hardware, calibration_text)
    check_estimators(hardware, estimators, f"{log}: ")
    detector = DetectorConfig(bar_radius_m=hardware.bar_radius_m)
    if config.get("sim"):
        detector = DetectorConfig(bar_radius_m=hardware.bar_radius_m, bearing_noise_rad=SIM_BEARING_NOISE_RAD,
                                  range_noise_m=SIM_RANGE_NOISE_M)  # fmt: skip
    recorder = None
    if out_log is not None:
        recorder = RecordingWriter(out_log)
        extra = {k: v for k, v in config.items() if k not in ("format_version", "hardware_toml", "calibration_toml")}
        recorder.config(hardware_text, calibration_text, {**extra, "replayed_from": str(log)})
    session = session_type(hardware)(hardware, calibration, rrd_path, f"replay-{log.stem}", recorder, None, detector,
                                     offline=True, estimators=estimators)  # fmt: skip
    recorded: list[dict] = []
    count = 0
    progress = StatusLine(out, f"replay {log.name}" + (f" (+{len(parts) - 1} parts)" if len(parts) > 1 else ""))
    try:
        for message in messages:
            count += 1
            try:
                if message.topic == MOCAP_TOPIC:
                    session.mocap(message.payload)
                elif message.topic.endswith("/scan"):
                    session.scan(message.payload, None)
                elif message.topic.endswith("/detections"):
                    session.detections(*message.payload)
                elif message.topic == STEP_TOPIC:
                    recorded.append(message.payload)
            except ValueError as e:  # e.g. a lidar the config does not name
                raise RecordingError(f"{log}: byte {message.offset}: {message.topic}: field 'lidar_id': {e}") from None
            if count % 500 == 0:
                progress.update(count, f"messages, {session.summary.steps} steps")
    finally:
        progress.update(count, f"messages, {session.summary.steps} steps")
        progress.close()
        summary = session.close()
    if summary_json is not None:
        Path(summary_json).parent.mkdir(parents=True, exist_ok=True)
        Path(summary_json).write_text(json.dumps(summary.as_json(), indent=2) + "\n")
    if out:
        for line in summary.lines():
            out.write(line + "\n")
        if report.error:
            out.write(f"warning: {report.error}; {report.unreadable_bytes} bytes not read\n")
    return summary, session.steps, recorded, report

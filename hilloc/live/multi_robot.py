"""Several robots in the live loop: ``[[robots]]`` in the hardware file (or ``--sim-robots N``).

``MultiRobotPipeline`` is ``LabPipeline`` with ``MultiRobotTracker`` in place of the single
robot's localizer (functional core: scans in, per-robot sets out; detections at their own
time, clock bounds, late detections folded in the same way). ``MultiRobotSession`` is the
live/replay ``Session`` judging every robot against its own rigid body: a step is *checked*
when every robot's truth decides it and *contained* when every robot's truth is inside its
set; the per-robot counts are in ``summary.robots``. Rerun: ``world/robots/<name>/...`` and
``plots/containment/<name>/...``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import rerun as rr

from hilloc.config import Calibration, Hardware, RobotHardware
from hilloc.estimators import OmnidirectionalMotion, SensorModel, SensorState
from hilloc.estimators.multi_robot import Body, MultiRobotState, MultiRobotStatus, MultiRobotTracker
from hilloc.evaluation.truth import INSIDE, OUTSIDE, GroundTruth, judge
from hilloc.frames import LidarScan, MocapFrame, join_sectors
from hilloc.geometry import FULL_CIRCLE, Arc, ConvexPolygon, warm_up
from hilloc.live.pipeline import (
    _elapsed_at_most,
    _moved_at_most,
    _plus,
    fold_late,
    markers_sector,
    turn_for_a_pass,
    window_with_a_pass,
)
from hilloc.live.rerun_sink import _circle, _loop
from hilloc.live.service import Session, Summary
from hilloc.perception.bar_detector import BackgroundModel, BarDetection, DetectorConfig, detect_bars

COLOURS = ([40, 200, 90], [240, 200, 40], [60, 200, 230], [230, 120, 220], [250, 140, 60], [150, 150, 255],
           [160, 230, 120], [255, 110, 110])  # fmt: skip


@dataclass(frozen=True)
class MultiStepResult:
    """What one scan did to the robots' sets."""

    step: int
    lidar_id: str
    time_s: float
    detections: tuple[BarDetection, ...]
    status: MultiRobotStatus
    late_by_s: float
    reinitialized: tuple[int, ...]  # robots started over from their start box
    state: MultiRobotState


def robots_of(hardware: Hardware) -> tuple[RobotHardware, ...]:
    """The configured robots, or the one robot of ``natnet.robot_body``."""
    return hardware.robots or (RobotHardware(hardware.natnet.robot_body, hardware.robot_radius_m, None, None),)


def with_sim_robots(hardware: Hardware, hardware_text: str, n: int) -> tuple[Hardware, str]:
    """The hardware (and its text, for the raw log) with ``n`` emulated robots as ``[[robots]]``:
    the first is ``natnet.robot_body``, the others ``<robot_body>2``...; each starts in the
    box of its region (``hilloc.simulation.scene.ROBOT_REGIONS``) grown by 0.1 m."""
    from hilloc.config import ConfigError, load_hardware
    from hilloc.simulation.scene import ROBOT_REGIONS

    if hardware.robots:
        raise ConfigError(f"--sim-robots: {hardware.path} already lists [[robots]]; give one or the other")
    if not 1 <= n <= len(ROBOT_REGIONS):
        raise ConfigError(f"--sim-robots: expected 1 to {len(ROBOT_REGIONS)} robots, got {n}")
    base = hardware.natnet.robot_body
    tables = [f"\n# --sim-robots {n}: the emulated lab's robots"]
    for k, ((cx, cy), (hx, hy)) in enumerate(ROBOT_REGIONS[:n]):
        box = [round(v, 6) for v in (cx - hx - 0.1, cy - hy - 0.1, cx + hx + 0.1, cy + hy + 0.1)]
        tables.append(f'[[robots]]\nname = "{base if k == 0 else f"{base}{k + 1}"}"\nstart = {box}')
    text = hardware_text.rstrip("\n") + "\n" + "\n".join(tables) + "\n"
    return load_hardware(hardware.path, text), text


class MultiRobotPipeline:
    """Scans of the lab's lidars to guaranteed sets for each of several robots."""

    def __init__(self, hardware: Hardware, calibration: Calibration, detector: DetectorConfig | None = None,
                 background_scans: int = 10, max_lag_s: float = 1.0) -> None:  # fmt: skip
        warm_up()  # the compiled geometry, before the first scan
        self.hardware = hardware
        self._sectors: dict[str, list[LidarScan]] = {}  # a revolution's sectors so far
        self.calibration = calibration
        self.robots = robots_of(hardware)
        self.lidar_index = {h.lidar_id: k for k, h in enumerate(hardware.lidars)}
        self.detector = detector or DetectorConfig(bar_radius_m=hardware.bar_radius_m)
        self.backgrounds = {h.lidar_id: BackgroundModel(self.detector.bins) for h in hardware.lidars}
        self.background_scans = background_scans
        self.max_lag_s = max_lag_s
        self.field = ConvexPolygon.hull(hardware.field_polygon)
        self.starts = [self.field & ConvexPolygon.box(*r.start) if r.start else self.field for r in self.robots]
        sensors, models = [], []
        for h in hardware.lidars:
            c = calibration.lidar(h.lidar_id)
            u = c.position_uncertainty_m
            sensors.append(SensorState(ConvexPolygon.box(c.x_m - u, c.y_m - u, c.x_m + u, c.y_m + u),
                                       Arc.around(c.heading_rad, c.heading_uncertainty_rad)))  # fmt: skip
            # As for one robot: a scan with candidates holds every robot's bar among them.
            models.append(SensorModel(c.bearing_bound_rad, c.range_bound_m, clutter=True, all_markers_detected=True))
        self.bodies = [Body(r.name, r.max_speed_mps or calibration.max_speed_mps, r.radius_m) for r in self.robots]
        self.v_max = max(b.max_speed_mps for b in self.bodies)
        self._motions = tuple(OmnidirectionalMotion(b.max_speed_mps) for b in self.bodies)
        self._previous_scans: dict[str, LidarScan] = {}  # each lidar's last scan, on the OptiTrack clock
        self.unswept_scans = 0  # scans not folded in: no window of them holds a pass over every bar
        self.tracker = MultiRobotTracker(self.starts, self.bodies, sensors, models)
        self.time_s: float | None = None
        self.steps = 0
        self.reinitializations = 0
        self.late_updates = 0
        self.too_late = 0

    def stream(self, scan: LidarScan) -> MultiStepResult | None:
        """Sectors of revolutions in (as the live loop reads them): each whole revolution is
        folded in scan-wise (several robots are not streamed sector-wise)."""
        parts = self._sectors.setdefault(scan.lidar_id, [])
        parts.append(scan)
        if not scan.ends_revolution:
            return None
        self._sectors[scan.lidar_id] = []
        return self.process(join_sectors(parts))

    def process(self, scan: LidarScan) -> MultiStepResult | None:
        """Fold one scan in; None while that lidar's background is still being learned."""
        if scan.lidar_id not in self.lidar_index:
            raise ValueError(f"scan from unknown lidar {scan.lidar_id!r}; configured: {sorted(self.lidar_index)}")
        offset = self.calibration.lidar(scan.lidar_id).clock_offset_s
        if offset:
            scan = replace(scan, t_start_s=scan.t_start_s - offset, t_end_s=scan.t_end_s - offset,
                           sample_times_s=scan.sample_times_s - offset)  # fmt: skip
        background = self.backgrounds[scan.lidar_id]
        previous, self._previous_scans[scan.lidar_id] = self._previous_scans.get(scan.lidar_id), scan
        if background.scans_learned < self.background_scans:
            background.learn(scan)
            return None
        # As LabPipeline.process: only samples that hold a pass over every bar's sector (the
        # scan, or the scan after the previous one's tail; review 9), else nothing is folded in.
        window = window_with_a_pass(scan, previous, self._pass_needs, self.detector.bearing_noise_rad)
        if window is None:
            self.unswept_scans += 1
            return None
        return self._fold(scan.lidar_id, tuple(detect_bars(window, background, self.detector)), scan.time_bound_s)

    def _pass_needs(self, lidar_id: str, first_angle_rad: float, first_s: float, last_s: float, direction: int,
                    time_bound_s: float) -> float:  # fmt: skip
        """``pipeline.PassNeeds`` over every robot's bar: the sector of all their sets, each grown
        by its own v_max to hold its bar at every time of the window."""
        markers = self.tracker.state.markers
        if self.time_s is not None:
            gap = max(_elapsed_at_most(max(t, self.time_s), min(t, self.time_s)) for t in (first_s, last_s))
            gap = _plus(gap, time_bound_s)
            markers = tuple(m.propagate((p,), FULL_CIRCLE, gap)[0][0]
                            for m, p in zip(self._motions, markers, strict=True))  # fmt: skip
        k = self.lidar_index[lidar_id]
        sector = markers_sector(self.tracker.sensors[k], self.tracker.models[k].bearing_bound_rad, markers,
                                self.detector.bearing_noise_rad)  # fmt: skip
        elapsed = _plus(_elapsed_at_most(last_s, first_s), time_bound_s)
        return turn_for_a_pass(sector, first_angle_rad, direction, elapsed, self.v_max, self.detector)

    def fold(self, lidar_id: str, detections: list[BarDetection]) -> MultiStepResult | None:
        """Detections on the lidar's clock (a detection-only log)."""
        if lidar_id not in self.lidar_index:
            raise ValueError(f"detections from unknown lidar {lidar_id!r}; configured: {sorted(self.lidar_index)}")
        offset = self.calibration.lidar(lidar_id).clock_offset_s
        bound = max((d.time_bound_s for d in detections), default=0.0)
        return self._fold(lidar_id, tuple(replace(d, time_s=d.time_s - offset) for d in detections), bound)

    def _fold(self, lidar_id: str, detections: tuple[BarDetection, ...], time_bound_s: float = 0.0):
        if not detections:
            return None
        # As LabPipeline._fold: sets at the newest detection's time, older ones with the
        # distance the fastest robot may have moved since (plus the clock bound).
        t = max(d.time_s for d in detections)
        self.steps += 1
        measurement = {self.lidar_index[lidar_id]: [
            replace(d.as_detection(),
                    motion_slack_m=_moved_at_most(self.v_max, _plus(_elapsed_at_most(t, d.time_s), time_bound_s)))
            for d in detections
        ]}  # fmt: skip
        late_by = 0.0
        if self.time_s is None or t >= self.time_s:
            if self.time_s is not None:
                self.tracker.predict(_elapsed_at_most(t, self.time_s))
            self.time_s = t
            status = self.tracker.update(measurement)
        else:
            late_by = _elapsed_at_most(self.time_s, t)
            if late_by > self.max_lag_s:
                self.too_late += 1
                return MultiStepResult(self.steps, lidar_id, self.time_s, detections, MultiRobotStatus(True), late_by,
                                       (), self.tracker.state)  # fmt: skip
            status = self._late_update(measurement, late_by)
        reinitialized: tuple[int, ...] = ()
        if not status.ok and status.robot is not None:
            self.tracker.reinitialize(status.robot, self.starts[status.robot])
            self.reinitializations += 1
            reinitialized = (status.robot,)
        return MultiStepResult(self.steps, lidar_id, self.time_s, detections, status, late_by, reinitialized,
                               self.tracker.state)  # fmt: skip

    def _late_update(self, measurement, late_by: float) -> MultiRobotStatus:
        """``fold_late`` of the single-robot pipeline, for every robot's sets at once."""
        status, folded = fold_late(self.tracker, measurement, late_by)
        self.late_updates += folded
        return status


@dataclass
class RobotCounts:
    checked: int = 0
    contained: int = 0
    body_contained: int = 0
    outside: int = 0
    undecided: int = 0
    unchecked: int = 0

    def as_json(self) -> dict:
        return dict(self.__dict__)


@dataclass
class MultiRobotSummary(Summary):
    """``Summary`` with per-robot counts; ``checked``/``contained`` count a step only when
    every robot's truth decides it / is inside its set."""

    robots: dict[str, RobotCounts] = field(default_factory=dict)

    def lines(self) -> list[str]:
        per_robot = [f"robot {name!r}: checked {c.checked}, marker inside {c.contained}, disk inside "
                     f"{c.body_contained}, proven outside {c.outside}, undecided {c.undecided}, unchecked {c.unchecked}"
                     for name, c in self.robots.items()]  # fmt: skip
        return [*super().lines(), *per_robot]

    def as_json(self) -> dict:
        return {**super().as_json(), "robots": {name: c.as_json() for name, c in self.robots.items()}}

    def live_json(self) -> dict:
        """The live summary contract with each robot's counts under ``robots`` (issue 15)."""
        return {**super().live_json(), "robots": {name: c.as_json() for name, c in self.robots.items()}}


class MultiRobotSession(Session):
    """``Session`` for several robots (see the module doc)."""

    def __init__(self, hardware: Hardware, calibration: Calibration, *args, **kwargs) -> None:
        super().__init__(hardware, calibration, *args, **kwargs)
        self.pipeline = MultiRobotPipeline(hardware, calibration, self.pipeline.detector)
        self.robots = robots_of(hardware)
        self.truths = {r.name: GroundTruth(r.name) for r in self.robots}
        self.summary = MultiRobotSummary(rrd_path=self.summary.rrd_path, log_path=self.summary.log_path,
                                         robots={r.name: RobotCounts() for r in self.robots})  # fmt: skip
        self._speeds = {b.name: b.max_speed_mps for b in self.pipeline.bodies}

    def mocap(self, frame: MocapFrame) -> None:
        if self.recorder_worker:
            self.recorder_worker.put(("mocap", (frame,)))
        for truth in self.truths.values():
            truth.add(frame)
        self._resolve_checks()

    def _step(self, result: MultiStepResult, arrived: float | None) -> None:
        if not result.status.ok and self.console:
            self.console.write(f"step {result.step}: {result.status.emptied}: {result.status.cause}"
                               + ("; its set re-initialised to its start box\n" if result.reinitialized
                                  else "; the scan is not used\n"))  # fmt: skip
        message = {
            "step": result.step, "lidar_id": result.lidar_id, "time_s": result.time_s, "ok": result.status.ok,
            "emptied": result.status.emptied, "cause": result.status.cause, "late_by_s": result.late_by_s,
            "reinitialized": bool(result.reinitialized),
            "marker_set": [list(p) for p in result.state.markers[0].points],
            "marker_sets": {r.name: [list(p) for p in m.points] for r, m in zip(self.robots, result.state.markers,
                                                                                 strict=True)},
        }  # fmt: skip
        self.steps.append(message)
        if self.recorder_worker:
            self.recorder_worker.put(("step", (message, result.time_s)))
        self.summary.steps += 1
        self.summary.empty_sets += not result.status.ok
        self.summary.areas_m2.append(max(m.area for m in result.state.markers))
        self.viewer_worker.put(("step", (result, arrived)))
        self._pending.append(result)
        self._resolve_checks()

    def _resolve_checks(self, final: bool = False) -> None:
        s = self.summary
        latest = min((t.latest_s for t in self.truths.values() if t.latest_s is not None), default=None)
        while self._pending and (final or (latest is not None and self._pending[0].time_s <= latest)):
            result = self._pending.popleft()
            verdicts = []
            for r, robot in enumerate(self.robots):
                counts = s.robots[robot.name]
                v = judge(self.truths[robot.name], result.time_s, result.state.markers[r], result.state.body(r),
                          robot.radius_m, self._speeds[robot.name])  # fmt: skip
                if v is None or not v.consistent:
                    counts.unchecked += 1
                elif not v.decided:
                    counts.undecided += 1
                else:
                    counts.checked += 1
                    counts.contained += v.marker == INSIDE
                    counts.outside += v.marker == OUTSIDE
                    counts.body_contained += v.body == INSIDE
                verdicts.append(v if v is not None and v.consistent and v.decided else None)
            if any(v is None for v in verdicts):
                s.undecided += 1
                continue
            s.checked += 1
            s.marker_contained += all(v.marker == INSIDE for v in verdicts)
            s.marker_outside += any(v.marker == OUTSIDE for v in verdicts)
            s.body_contained += all(v.body == INSIDE for v in verdicts)
            self.viewer_worker.put(("check", (result, verdicts)))

    def _log(self, kind: str, payload) -> None:
        if kind == "step":
            self._log_step(*payload)
        elif kind == "check":
            self._log_check(*payload)
        else:
            super()._log(kind, payload)

    def _log_step(self, result: MultiStepResult, arrived: float | None) -> None:
        import time

        sink = self.rerun
        sink._time(result.time_s, result.step)
        c = self.pipeline.calibration.lidar(result.lidar_id)
        world = [c.heading_rad + d.bearing_rad for d in result.detections]
        points = [[c.x_m + d.range_m * math.cos(w), c.y_m + d.range_m * math.sin(w)]
                  for d, w in zip(result.detections, world, strict=True)]  # fmt: skip
        detections = rr.Points2D(points, radii=0.02, colors=[[255, 60, 200]])
        sink.rec.log(f"world/lidars/{result.lidar_id}/detections", detections)
        for r, robot in enumerate(self.robots):
            colour = COLOURS[r % len(COLOURS)] if result.status.ok else [230, 40, 40]
            sink.rec.log(f"world/robots/{robot.name}/marker_set",
                         rr.LineStrips2D([_loop(result.state.markers[r])], colors=[colour]))  # fmt: skip
            sink.rec.log(f"world/robots/{robot.name}/body_set",
                         rr.LineStrips2D([_loop(result.state.body(r))], colors=[[40, 140, 220]]))  # fmt: skip
            sink.rec.log(f"plots/area/{robot.name}", rr.Scalars([result.state.markers[r].area]))
        if not result.status.ok:
            sink.rec.log("events/empty_set", rr.TextLog(f"{result.status.emptied}: {result.status.cause}",
                                                        level="WARN"))  # fmt: skip
        if arrived is not None:
            latency = time.monotonic() - arrived
            self.summary.latencies_s.append(latency)
            sink.rec.log("plots/latency/step", rr.Scalars([1000 * latency]))

    def _log_check(self, result: MultiStepResult, verdicts) -> None:
        sink = self.rerun
        sink._time(result.time_s, result.step)
        for robot, v in zip(self.robots, verdicts, strict=True):
            x, y = v.truth_xy
            sink.rec.log(f"world/robots/{robot.name}/truth",
                         rr.LineStrips2D([_circle(x, y, robot.radius_m)], colors=[[250, 250, 250]]))  # fmt: skip
            sink.rec.log(f"plots/containment/{robot.name}/marker", rr.Scalars([float(v.marker == INSIDE)]))
            sink.rec.log(f"plots/containment/{robot.name}/body", rr.Scalars([float(v.body == INSIDE)]))

    def close(self) -> Summary:
        summary = super().close()
        summary.truth_lines = [line for name, t in self.truths.items() for line in t.counts.lines(name)]
        return summary

"""The Rerun sink: one recording per session, streamed to a viewer and saved to an .rrd.

The entity tree mirrors the world: ``world/field``, ``world/lidars/<id>`` (calibrated
pose, position uncertainty set, heading), ``world/lidars/<id>/scan`` and ``/detections``,
``world/robot/marker_set``, ``world/robot/body_set``, ``world/robot/truth`` (the
OptiTrack disk) and ``/trail``; time series under ``plots/`` (containment 0/1, set areas,
boundary distance, per-step latency, device rates); ``events`` (a text log of empty sets
and device events, lidars named by their id). With ``--estimators``, each other estimator has
its own tree: ``world/estimators/<name>/set`` (its ellipse, in its own colour),
``plots/estimators/<name>/containment``, ``/area`` and ``/step_ms`` (the polytope's step time
too), shown in the same plots as the polytope's, named in their legends.

Views are Rerun's 2-D views, which are orthographic but draw +y down: ``world`` carries a
transform that mirrors y, so the lab's axes (x right, y up) and counter-clockwise angles
appear as they are while the data stays in lab coordinates. The "follow" view has its
origin at ``world/robot/follow``, a frame moved to the marker set's centre at every step.
Timelines: ``wall_time`` (the host's clock), ``sensor_time`` (the sets' own time, host
monotonic seconds) and ``step``. A sink never changes an estimate; a viewer that cannot
be reached is a warning, and the .rrd is written all the same.

Memory: the SDK's file sink holds on to bookkeeping for every chunk it wrote until the file
is finished (measured: ~18 MB/min at the default 0.2 s batching; ``benchmarks/bench_soak.py``).
So chunks are batched every ``FLUSH_TICK_S`` and a long session's recording is split into
parts of ``part_s`` seconds (``<session>.rrd``, ``<session>-002.rrd``, ...), each with the
static scene and the layout, which the viewer opens together (``rerun <session>*.rrd``).
"""

from __future__ import annotations

import datetime
import math
import socket
import time
from collections import deque
from collections.abc import Mapping
from pathlib import Path
from urllib.parse import urlparse

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from hilloc.config import Calibration, Hardware
from hilloc.evaluation.containment import Containment
from hilloc.frames import LidarScan
from hilloc.geometry import ConvexPolygon
from hilloc.live.pipeline import StepResult
from hilloc.live.status import name_lidars

VIEWER_PORT = 9876
DEFAULT_VIEWER_URL = f"rerun+http://127.0.0.1:{VIEWER_PORT}/proxy"
#: Batching period of the recording stream (s): what a viewer lags by, at most.
FLUSH_TICK_S = 0.5
#: A recording part is finished and a new one begun after this long (s).
RRD_PART_S = 300.0
#: Half-width of the follow view (m): the robot disk (r = 0.12 m) and its sets fill a third of it.
FOLLOW_HALF_WIDTH_M = 0.45

GREY, WHITE = [130, 130, 130], [245, 245, 245]
MARKER_GREEN, EMPTY_RED, BODY_BLUE = [40, 210, 90], [235, 50, 50], [70, 150, 255]
LIDAR_ORANGE, SCAN_BLUE, DETECTION_PINK = [255, 165, 0], [110, 150, 220], [255, 60, 200]
#: Each estimator's colour (the polytope's is the marker set's green).
ESTIMATOR_COLOURS = {"polytope": MARKER_GREEN, "ellipsoid": [255, 205, 40], "ekf": [200, 110, 255]}
ESTIMATOR_NAMES = {"polytope": "polytope localizer", "ellipsoid": "ellipsoidal filter", "ekf": "EKF 99 % ellipse"}
DOT = rr.Radius.ui_points(5.0)  # the same size on screen at every zoom (map and close-up)


def _loop(polygon: ConvexPolygon) -> np.ndarray:
    v = np.asarray(polygon.vertices, dtype=float)
    return np.vstack((v, v[:1])) if len(v) else np.zeros((0, 2))


def _circle(x: float, y: float, r: float, n: int = 48) -> np.ndarray:
    t = np.linspace(0, 2 * math.pi, n + 1)
    return np.column_stack((x + r * np.cos(t), y + r * np.sin(t)))


def viewer_reachable(url: str, timeout_s: float = 0.5) -> str | None:
    """None if something listens at the viewer's address, else why not (one line)."""
    where = urlparse(url)
    host, port = where.hostname or "127.0.0.1", where.port or VIEWER_PORT
    try:
        with socket.create_connection((host, port), timeout=timeout_s):
            return None
    except OSError as e:
        return e.strerror or type(e).__name__


class RerunSink:
    """Logs a session to ``rrd_path`` and, with ``viewer`` = "spawn" (a new viewer) or
    "connect" (a running one at ``url``), to a viewer. ``warning`` says why no viewer gets
    the data, if none does. ``RERUN=off`` disables it all (``enabled`` is then False)."""

    def __init__(
        self,
        session: str,
        rrd_path: Path | str,
        hardware: Hardware,
        calibration: Calibration,
        viewer: str | None = None,
        url: str | None = None,
        memory_limit: str = "1GB",
        trail_length: int = 600,
        part_s: float = RRD_PART_S,
        clock=time.monotonic,
        estimators: tuple[str, ...] = (),
    ) -> None:
        self.rrd_path = Path(rrd_path)
        self.estimators = tuple(estimators)
        self.hardware = hardware
        self.calibration = calibration
        self.lidar_ids = tuple(h.lidar_id for h in hardware.lidars)
        self.warning: str | None = None
        self.viewer_url: str | None = None
        self.parts = [self.rrd_path]
        self.part_s = part_s
        self.clock = clock
        batching = rr.ChunkBatcherConfig(flush_tick=datetime.timedelta(seconds=FLUSH_TICK_S))
        self.rec = rr.RecordingStream("hilloc", recording_id=session, batcher_config=batching)
        self.enabled = self.rec.is_enabled()
        self._trail: deque[tuple[float, float]] = deque(maxlen=trail_length)
        self._wall_offset_s: float | None = None  # wall clock minus monotonic clock
        if not self.enabled:
            self.warning = "Rerun is disabled (RERUN=off): no .rrd recording, no viewer"
            return
        self.rrd_path.parent.mkdir(parents=True, exist_ok=True)
        sinks: list = [rr.FileSink(str(self.rrd_path))]
        if viewer == "spawn":
            url = DEFAULT_VIEWER_URL  # a spawned viewer listens on the default port
            if viewer_reachable(url) is not None:  # else a viewer is already there: use it
                try:
                    self.rec.spawn(port=VIEWER_PORT, connect=False, memory_limit=memory_limit)
                except Exception as e:  # noqa: BLE001 - no viewer is a warning, never fatal
                    self.warning = f"could not start a Rerun viewer ({e}); recording to {self.rrd_path} only"
        if viewer in ("spawn", "connect") and self.warning is None:
            url = url or DEFAULT_VIEWER_URL
            why = viewer_reachable(url)
            if why is None:
                sinks.append(rr.GrpcSink(url))
                self.viewer_url = url
            else:
                self.warning = f"no Rerun viewer at {url} ({why}); recording to {self.rrd_path} only"
        self._part_started = clock()
        self.rec.set_sinks(*sinks)
        self.rec.send_blueprint(self.blueprint(hardware, self.estimators))
        self._static()

    @staticmethod
    def blueprint(hardware: Hardware, estimators: tuple[str, ...] = ()) -> rrb.Blueprint:
        field = np.asarray(hardware.field_polygon)
        margin = 0.6
        (x0, y0), (x1, y1) = field.min(axis=0) - margin, field.max(axis=0) + margin
        # The world frame mirrors y, so a lab y range appears negated in the view's own frame.
        map_bounds = rrb.VisualBounds2D(x_range=[x0, x1], y_range=[-y1, -y0])
        w = FOLLOW_HALF_WIDTH_M
        follow_bounds = rrb.VisualBounds2D(x_range=[-w, w], y_range=[-w, w])
        plot = rrb.PlotLegend(corner="LeftTop")
        enc = rrb.encodings
        columns = rrb.archetypes.TextLogColumns(
            timeline_columns=[enc.TimelineColumn("wall_time"), enc.TimelineColumn("sensor_time", visible=False),
                              enc.TimelineColumn("step", visible=False)],
            text_log_columns=[enc.TextLogColumn("LogLevel"), enc.TextLogColumn("Body"),
                              enc.TextLogColumn("EntityPath", visible=False)],
        )
        sides = [n for n in estimators if n != "polytope"]

        def plots(kind: str, polytope: str) -> dict:
            """A plot of the polytope's series and each other estimator's of that kind."""
            if not sides:
                return {"origin": polytope}
            others = [f"/plots/estimators/{n}/{kind}" for n in sides]
            return {"origin": "/plots", "contents": [f"{polytope}/**", *others]}

        step_time = [rrb.TimeSeriesView(name="estimator step time (ms)", origin="/plots/estimators",
                                        contents=[f"/plots/estimators/{n}/step_ms" for n in estimators],
                                        plot_legend=plot)] if estimators else []  # fmt: skip
        return rrb.Blueprint(
            rrb.Horizontal(
                rrb.Vertical(
                    rrb.Spatial2DView(name="lab map: test field (grey), lidars (orange), robot; x right, y up, m",
                                      origin="/", contents=["/world/**", "- /world/robot/follow/**"],
                                      visual_bounds=map_bounds),
                    rrb.TextLogView(name="events: empty sets, devices", origin="/events", columns=columns),
                    row_shares=[3, 1],
                ),
                rrb.Vertical(
                    rrb.Spatial2DView(name=f"robot close-up ({2 * w:.1f} m across, follows the marker set)",
                                      origin="/world/robot/follow", contents=["/world/**"],
                                      visual_bounds=follow_bounds),
                    rrb.Grid(
                        rrb.TimeSeriesView(name="truth inside the set? (1 = yes)", **plots("containment",
                                                                                             "/plots/containment"),
                                           axis_y=rrb.ScalarAxis(range=(-0.1, 1.1)), plot_legend=plot),
                        rrb.TimeSeriesView(name="set area (cm²)", **plots("area", "/plots/area"), plot_legend=plot),
                        rrb.TimeSeriesView(name="latency scan -> sets (ms)", origin="/plots/latency",
                                           plot_legend=plot),
                        rrb.TimeSeriesView(name="lidar scans/s", origin="/plots/rates/lidars", plot_legend=plot,
                                           axis_y=rrb.ScalarAxis(range=(0.0, 15.0))),
                        rrb.TimeSeriesView(name="OptiTrack frames/s", origin="/plots/rates/optitrack",
                                           plot_legend=plot, axis_y=rrb.ScalarAxis(range=(0.0, 260.0))),
                        *step_time,
                        grid_columns=3,
                    ),
                    row_shares=[3, 2],
                ),
                column_shares=[1, 1],
            ),
            rrb.TimePanel(timeline="wall_time", state="collapsed"),
            collapse_panels=True,
        )  # fmt: skip

    def _static(self) -> None:
        log = self.rec.log
        log("world", rr.Transform3D(scale=[1.0, -1.0, 1.0]), static=True)  # lab y up on screen
        field = ConvexPolygon.hull(self.hardware.field_polygon)
        log("world/field", rr.LineStrips2D([_loop(field)], colors=[GREY], labels=["test field"], show_labels=False,
                                           draw_order=1), static=True)  # fmt: skip
        for c in self.calibration.lidars:
            here = [[c.x_m, c.y_m]]
            log(f"world/lidars/{c.lidar_id}", rr.Points2D(here, radii=DOT, labels=[c.lidar_id], colors=[LIDAR_ORANGE],
                                                          draw_order=30), static=True)  # fmt: skip
            heading = [[0.4 * math.cos(c.heading_rad), 0.4 * math.sin(c.heading_rad)]]
            log(f"world/lidars/{c.lidar_id}/heading", rr.Arrows2D(origins=here, vectors=heading, colors=[LIDAR_ORANGE],
                                                                  draw_order=29), static=True)  # fmt: skip
            u = c.position_uncertainty_m
            box = ConvexPolygon.box(c.x_m - u, c.y_m - u, c.x_m + u, c.y_m + u)
            log(f"world/lidars/{c.lidar_id}/uncertainty", rr.LineStrips2D([_loop(box)], colors=[LIDAR_ORANGE]))
        # The close-up's legend: points fixed in the follow frame (which moves with the set),
        # so they stay in its top-left corner; the lab map does not show them.
        w = FOLLOW_HALF_WIDTH_M
        names = ["marker set (bar inside)", "robot set (body inside)", "robot, OptiTrack", "detections", "scan points"]
        colours = [MARKER_GREEN, BODY_BLUE, WHITE, DETECTION_PINK, SCAN_BLUE]
        for name in self.estimators:
            if name != "polytope":
                names.append(f"{ESTIMATOR_NAMES[name]} (marker)")
                colours.append(ESTIMATOR_COLOURS[name])
        ys = -w + 0.05 + 0.06 * np.arange(len(names))  # the follow frame mirrors y: -w is the top
        log("world/robot/follow/legend", rr.Points2D(np.column_stack((np.full(len(names), -w + 0.04), ys)),
                                                     colors=colours, radii=DOT, labels=names,
                                                     draw_order=60), static=True)  # fmt: skip

        self._series_names()

    def _series_names(self) -> None:
        """Each estimator's series named and coloured as its set (for the plots' legends); line
        widths decrease in the order the viewer draws them (by entity path: polytope robot and
        marker, then EKF, then ellipsoid), so series at the same value (all at 1 while all
        contain the truth) show as nested stripes instead of hiding each other."""
        if not self.estimators:
            return
        log = self.rec.log
        widths = {"ekf": 3.0, "ellipsoid": 1.5}
        for name in self.estimators:
            colour, label = ESTIMATOR_COLOURS[name], ESTIMATOR_NAMES[name]
            kinds = ("step_ms",) if name == "polytope" else ("containment", "area", "step_ms")
            for kind in kinds:
                log(f"plots/estimators/{name}/{kind}",
                    rr.SeriesLines(colors=[colour], names=[label], widths=[widths.get(name, 2.0)]), static=True)
        for path, colour, label, width in (
            ("plots/containment/body", BODY_BLUE, "polytope robot set", 8.0),
            ("plots/containment/marker", MARKER_GREEN, "polytope marker set", 5.5),
            ("plots/area/marker_set", MARKER_GREEN, "polytope marker set", 2.0),
            ("plots/area/robot_set", BODY_BLUE, "polytope robot set", 2.0),
        ):
            log(path, rr.SeriesLines(colors=[colour], names=[label], widths=[width]), static=True)

    def _next_part(self) -> None:
        """Finish the current .rrd and go on in a new one once it covers ``part_s``."""
        if self.clock() - self._part_started < self.part_s:
            return
        self._part_started = self.clock()
        path = self.rrd_path.with_name(f"{self.rrd_path.stem}-{len(self.parts) + 1:03d}{self.rrd_path.suffix}")
        self.parts.append(path)
        sinks: list = [rr.FileSink(str(path))]
        if self.viewer_url:
            sinks.append(rr.GrpcSink(self.viewer_url))
        self.rec.set_sinks(*sinks)
        # Each part stands alone: the layout (not made active: a viewer keeps the user's) and the scene.
        self.rec.send_blueprint(self.blueprint(self.hardware, self.estimators), make_active=False)
        self._static()

    def _time(self, time_s: float, step: int | None = None) -> None:
        self._next_part()
        self.rec.set_time("sensor_time", duration=time_s)
        if self._wall_offset_s is not None:
            self.rec.set_time("wall_time", timestamp=time_s + self._wall_offset_s)
        if step is not None:
            self.rec.set_time("step", sequence=step)

    def scan(self, scan: LidarScan) -> None:
        """The scan's points in the world, through the lidar's calibrated pose."""
        if not self.enabled:
            return
        self._wall_offset_s = scan.wall_time_s - scan.t_end_s
        c = self.calibration.lidar(scan.lidar_id)
        world = c.heading_rad + scan.angles_rad
        points = np.column_stack((c.x_m + scan.ranges_m * np.cos(world), c.y_m + scan.ranges_m * np.sin(world)))
        self._time(scan.t_end_s)
        self.rec.log(f"world/lidars/{scan.lidar_id}/scan",
                     rr.Points2D(points, radii=rr.Radius.ui_points(2.0), colors=[SCAN_BLUE], draw_order=5))  # fmt: skip

    def step(self, result: StepResult, latency_s: float | None) -> None:
        """The sets after a step, as soon as they are computed."""
        if not self.enabled:
            return
        self._time(result.time_s, result.step)
        log = self.rec.log
        state = result.state
        marker = state.markers[0]
        c = self.calibration.lidar(result.lidar_id)
        world = [c.heading_rad + d.bearing_rad for d in result.detections]
        points = [[c.x_m + d.range_m * math.cos(w), c.y_m + d.range_m * math.sin(w)]
                  for d, w in zip(result.detections, world, strict=True)]  # fmt: skip
        log(f"world/lidars/{result.lidar_id}/detections",
            rr.Points2D(points, radii=DOT, colors=[DETECTION_PINK], show_labels=False, draw_order=40,
                        labels=[f"{result.lidar_id} detection"] * len(points)))  # fmt: skip
        ok = result.status.ok
        quiet = {"show_labels": False}  # named in the close-up's legend (labels would overlap)
        log("world/robot/marker_set", rr.LineStrips2D([_loop(marker)], colors=[MARKER_GREEN if ok else EMPTY_RED],
                                                      radii=rr.Radius.ui_points(2.5), labels=["marker set"],
                                                      draw_order=50, **quiet))  # fmt: skip
        log("world/robot/body_set", rr.LineStrips2D([_loop(state.body)], colors=[BODY_BLUE],
                                                    radii=rr.Radius.ui_points(2.0), labels=["robot set"],
                                                    draw_order=45, **quiet))  # fmt: skip
        if len(marker.vertices):
            cx, cy = np.mean(np.asarray(marker.vertices, dtype=float), axis=0)
            log("world/robot/follow", rr.Transform3D(translation=[cx, cy, 0.0], scale=[1.0, -1.0, 1.0]))
        for k, s in enumerate(state.sensors):
            log(f"world/lidars/{self.lidar_ids[k]}/uncertainty", rr.LineStrips2D([_loop(s.position)],
                                                                                 colors=[LIDAR_ORANGE]))  # fmt: skip
        if not ok:
            cause = name_lidars(f"{result.status.emptied} emptied by {result.status.cause}", self.lidar_ids)
            self.event(f"{result.lidar_id}: step {result.step}: {cause}; marker set re-initialised", "WARN")
        log("plots/area/marker_set", rr.Scalars([1e4 * marker.area]))
        log("plots/area/robot_set", rr.Scalars([1e4 * state.body.area]))
        if latency_s is not None:
            log("plots/latency/step", rr.Scalars([1000 * latency_s]))

    def check(self, result: StepResult, check: Containment, truth_xy: tuple[float, float]) -> None:
        """The ground truth at a step's time and the containment check (when OptiTrack has it)."""
        if not self.enabled:
            return
        self._time(result.time_s, result.step)
        log = self.rec.log
        x, y = truth_xy
        self._trail.append((x, y))
        disk = _circle(x, y, self.hardware.robot_radius_m)
        log("world/robot/truth", rr.LineStrips2D([disk], colors=[WHITE], radii=rr.Radius.ui_points(1.5),
                                                 labels=["robot (OptiTrack)"], show_labels=False,
                                                 draw_order=48))  # fmt: skip
        log("world/robot/truth/trail", rr.LineStrips2D([np.array(self._trail)], colors=[GREY], draw_order=10))
        log("plots/containment/marker", rr.Scalars([float(check.marker_inside)]))
        log("plots/containment/body", rr.Scalars([float(check.body_inside)]))
        log("plots/boundary_distance", rr.Scalars([check.boundary_distance_m]))

    def side_step(self, result: StepResult, steps, polytope_step_s: float) -> None:
        """The other estimators' sets after a pipeline step (``hilloc.live.comparison``)."""
        if not self.enabled:
            return
        self._time(result.time_s, result.step)
        log = self.rec.log
        if "polytope" in self.estimators:
            log("plots/estimators/polytope/step_ms", rr.Scalars([1000 * polytope_step_s]))
        for s in steps:
            log(f"world/estimators/{s.name}/set",
                rr.LineStrips2D([s.ellipse.outline(64)], colors=[ESTIMATOR_COLOURS[s.name]],
                                radii=rr.Radius.ui_points(2.0), labels=[ESTIMATOR_NAMES[s.name]], show_labels=False,
                                draw_order=47))  # fmt: skip
            log(f"plots/estimators/{s.name}/area", rr.Scalars([1e4 * s.ellipse.volume_2d()]))
            log(f"plots/estimators/{s.name}/step_ms", rr.Scalars([1000 * s.step_s]))
            if not s.ok:
                cause = name_lidars(s.cause or "fault", self.lidar_ids)
                self.event(f"{ESTIMATOR_NAMES[s.name]}: step {s.step}: {cause}; batch dropped, prediction kept",
                           "WARN")  # fmt: skip

    def side_check(self, result: StepResult, step, inside: bool) -> None:
        """Another estimator's containment at a step (when the ground truth decides it)."""
        if not self.enabled:
            return
        self._time(result.time_s, result.step)
        self.rec.log(f"plots/estimators/{step.name}/containment", rr.Scalars([float(inside)]))

    def rates(self, time_s: float, rates: Mapping[str, float]) -> None:
        """Per-second rates (scans/s of each lidar, OptiTrack frames/s, sink drops/s)."""
        if not self.enabled:
            return
        self._time(time_s)
        for name, value in rates.items():
            kind = "optitrack" if name.startswith("optitrack") else "lidars"
            self.rec.log(f"plots/rates/{kind}/{name}", rr.Scalars([float(value)]))

    def event(self, text: str, level: str = "INFO", time_s: float | None = None) -> None:
        """A line in the events panel (device connected or lost, empty set)."""
        if not self.enabled:
            return
        if time_s is not None:
            self._time(time_s)
        self.rec.log("events", rr.TextLog(text, level=level))

    def close(self, timeout_s: float = 10.0) -> None:
        """Flush before exit (the SDK's exit-time flush times out and drops data); a viewer
        gone mid-run costs at most ``timeout_s`` and never the file."""
        if not self.enabled:
            return
        if self.viewer_url and viewer_reachable(self.viewer_url) is not None:
            timeout_s = 1.0  # the viewer went away: the file sink is flushed all the same
        try:
            self.rec.flush(timeout_sec=timeout_s)
        except Exception as e:  # noqa: BLE001 - a viewer that stopped listening
            self.warning = f"the Rerun viewer at {self.viewer_url} stopped listening ({e})"
        self.rec.disconnect()

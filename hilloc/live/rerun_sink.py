"""The Rerun sink: one recording per session, streamed to a viewer and saved to an .rrd.

The entity tree mirrors the world: ``world/field``, ``world/lidars/<id>`` (calibrated
pose, position uncertainty set, heading arc), ``world/lidars/<id>/scan`` and
``/detections``, ``world/robot/marker_set``, ``world/robot/body_set``,
``world/robot/truth`` (the OptiTrack disk) and ``/trail``; time series under ``plots/``
(containment 0/1, set area, boundary distance, per-step latency, reader health).

Views are top-down **3-D** (z = 0, world up +Z), not Rerun's 2-D views, which are Y-down:
the lab's counter-clockwise angles and axes then appear as they are. Timelines:
``sensor_time`` (the sets' own time, seconds on the host monotonic clock) and ``step``.
A sink never changes an estimate.
"""

from __future__ import annotations

import math
from collections import deque
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from hilloc.config import Calibration, Hardware
from hilloc.evaluation.containment import Containment
from hilloc.frames import LidarScan
from hilloc.geometry import ConvexPolygon
from hilloc.live.pipeline import StepResult


def _loop(polygon: ConvexPolygon) -> np.ndarray:
    v = polygon.vertices
    if len(v) == 0:
        return np.zeros((0, 3))
    closed = np.vstack((v, v[:1]))
    return np.column_stack((closed, np.zeros(len(closed))))


def _circle(x: float, y: float, r: float, n: int = 48) -> np.ndarray:
    t = np.linspace(0, 2 * math.pi, n + 1)
    return np.column_stack((x + r * np.cos(t), y + r * np.sin(t), np.zeros(n + 1)))


class RerunSink:
    """Logs a session. ``viewer``: "spawn" a viewer, "connect" to a running one (``url``),
    or None (file only). ``memory_limit`` bounds a spawned viewer for long sessions."""

    def __init__(
        self,
        session: str,
        rrd_path: Path | str,
        hardware: Hardware,
        calibration: Calibration,
        viewer: str | None = None,
        url: str | None = None,
        memory_limit: str = "2GB",
        trail_length: int = 600,
    ) -> None:
        self.rrd_path = Path(rrd_path)
        self.rrd_path.parent.mkdir(parents=True, exist_ok=True)
        self.rec = rr.RecordingStream("hilloc", recording_id=session)
        sinks: list = [rr.FileSink(str(self.rrd_path))]
        if viewer == "spawn":
            rr.spawn(port=9876, connect=False, memory_limit=memory_limit)
            sinks.append(rr.GrpcSink())
        elif viewer == "connect":
            sinks.append(rr.GrpcSink(url) if url else rr.GrpcSink())
        self.rec.set_sinks(*sinks)
        self.hardware = hardware
        self.calibration = calibration
        self._trail: deque[tuple[float, float, float]] = deque(maxlen=trail_length)
        self.rec.send_blueprint(self.blueprint())
        self._static()

    @staticmethod
    def blueprint() -> rrb.Blueprint:
        return rrb.Blueprint(
            rrb.Horizontal(
                rrb.Spatial3DView(name="lab (top-down, x right, y up)", origin="world"),
                rrb.Vertical(
                    rrb.TimeSeriesView(name="containment", origin="plots/containment"),
                    rrb.TimeSeriesView(name="set area m^2", origin="plots/area"),
                    rrb.TimeSeriesView(name="boundary distance m", origin="plots/boundary_distance"),
                    rrb.TimeSeriesView(name="latency ms", origin="plots/latency"),
                    rrb.TimeSeriesView(name="readers", origin="plots/health"),
                ),
                column_shares=[3, 2],
            ),
            collapse_panels=True,
        )

    def _static(self) -> None:
        log = self.rec.log
        log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        field = ConvexPolygon.hull(self.hardware.field_polygon)
        log("world/field", rr.LineStrips3D([_loop(field)], colors=[[120, 120, 120]]), static=True)
        for c in self.calibration.lidars:
            u = c.position_uncertainty_m
            box = ConvexPolygon.box(c.x_m - u, c.y_m - u, c.x_m + u, c.y_m + u)
            tip = (c.x_m + 0.25 * math.cos(c.heading_rad), c.y_m + 0.25 * math.sin(c.heading_rad), 0.0)
            here = [[c.x_m, c.y_m, 0.0]]
            orange = [[255, 160, 0]]
            log(
                f"world/lidars/{c.lidar_id}",
                rr.Points3D(here, radii=0.03, labels=[c.lidar_id], colors=orange),
                static=True,
            )
            arrow = rr.Arrows3D(origins=here, vectors=[[tip[0] - c.x_m, tip[1] - c.y_m, 0.0]])
            log(f"world/lidars/{c.lidar_id}/heading", arrow, static=True)
            log(f"world/lidars/{c.lidar_id}/uncertainty", rr.LineStrips3D([_loop(box)], colors=[[255, 160, 0]]))

    def _time(self, time_s: float, step: int | None = None) -> None:
        self.rec.set_time("sensor_time", duration=time_s)
        if step is not None:
            self.rec.set_time("step", sequence=step)

    def scan(self, scan: LidarScan) -> None:
        """The scan's points in the world, through the lidar's calibrated pose."""
        c = self.calibration.lidar(scan.lidar_id)
        world = c.heading_rad + scan.angles_rad
        points = np.column_stack((c.x_m + scan.ranges_m * np.cos(world), c.y_m + scan.ranges_m * np.sin(world),
                                  np.zeros(len(scan))))  # fmt: skip
        self._time(scan.t_end_s)
        self.rec.log(f"world/lidars/{scan.lidar_id}/scan", rr.Points3D(points, radii=0.008, colors=[[90, 160, 255]]))

    def step(self, result: StepResult, latency_s: float | None) -> None:
        """The sets after a step, as soon as they are computed."""
        self._time(result.time_s, result.step)
        log = self.rec.log
        state = result.state
        c = self.calibration.lidar(result.lidar_id)
        world = [c.heading_rad + d.bearing_rad for d in result.detections]
        points = [[c.x_m + d.range_m * math.cos(w), c.y_m + d.range_m * math.sin(w), 0.0]
                  for d, w in zip(result.detections, world, strict=True)]  # fmt: skip
        log(f"world/lidars/{result.lidar_id}/detections", rr.Points3D(points, radii=0.02, colors=[[255, 60, 200]]))
        colour = [40, 200, 90] if result.status.ok else [230, 40, 40]
        log("world/robot/marker_set", rr.LineStrips3D([_loop(state.markers[0])], colors=[colour]))
        log("world/robot/body_set", rr.LineStrips3D([_loop(state.body)], colors=[[40, 140, 220]]))
        for k, s in enumerate(state.sensors):
            lidar_id = self.hardware.lidars[k].lidar_id
            log(f"world/lidars/{lidar_id}/uncertainty", rr.LineStrips3D([_loop(s.position)], colors=[[255, 160, 0]]))
        if not result.status.ok:
            log("events/empty_set", rr.TextLog(f"{result.status.emptied}: {result.status.cause}", level="WARN"))
        log("plots/area/marker_set", rr.Scalars([state.markers[0].area]))
        if latency_s is not None:
            log("plots/latency/step", rr.Scalars([1000 * latency_s]))

    def check(self, result: StepResult, check: Containment, truth_xy: tuple[float, float]) -> None:
        """The ground truth at a step's time and the containment check (when OptiTrack has it)."""
        self._time(result.time_s, result.step)
        log = self.rec.log
        x, y = truth_xy
        self._trail.append((x, y, 0.0))
        disk = _circle(x, y, self.hardware.robot_radius_m)
        log("world/robot/truth", rr.LineStrips3D([disk], colors=[[250, 250, 250]]))
        log("world/robot/truth/trail", rr.LineStrips3D([np.array(self._trail)], colors=[[180, 180, 180]]))
        log("plots/containment/marker", rr.Scalars([float(check.marker_inside)]))
        log("plots/containment/body", rr.Scalars([float(check.body_inside)]))
        log("plots/boundary_distance", rr.Scalars([check.boundary_distance_m]))

    def health(self, time_s: float, counters: dict[str, float]) -> None:
        self._time(time_s)
        for name, value in counters.items():
            self.rec.log(f"plots/health/{name}", rr.Scalars([float(value)]))

    def close(self) -> None:
        """Flush before exit: the exit-time flush of the SDK times out and drops data."""
        self.rec.flush(timeout_sec=30.0)
        self.rec.disconnect()

"""Several robots at once, one marker bar each, with latent correspondence across them.

Every robot is a body of its own: its bar's set P_r, its own v_max (the omnidirectional
motion of ``hilloc.estimators.motion``) and body radius. A detection may be of any robot's
bar or of clutter, and which is never known: it is the latent correspondence of Li et al.
2023, Sec. 5.4 (eq. 17-21), with the robots in the place of the identical markers of one
body and no rigid distance between them (they move independently). The same pruning
(``hilloc.estimators.correspondence.prune``) keeps, for each detection, the robots some
feasible matching gives it to, and updates robot r only when r is matched in *every*
feasible matching, with the hull of its sets over the detections that may be its bar
(eq. 21). No matching is enumerated.

Assumptions (each sensor's ``SensorModel``): a detection is of at most one bar and a bar
gives at most one detection per scan (bars closer than the detector separates break it: that
is 2 R + 2 e_r + D (2 e_a + 1.5 deg) at range D, ``bar_detector``'s resolution, about 0.5 m
at 1 m with the lab's bounds, far more than the robots' radii); with ``all_markers_detected``
every robot's bar is among a scan's detections (another robot hiding a bar breaks it: the
step reports no feasible matching when nothing takes the hidden bar's place, and leaves the
sets as they were; a clutter detection can take its place unnoticed).
Under them the true matching is feasible, so (as in ``correspondence``'s proof) every true
pair survives, and each robot's set stays outer. The sensors' sets are held fixed here (the
single-robot localizer refines them; with several bodies that is left out).

Pure: no clock, no I/O. ``predict`` / ``update`` / ``state`` like the other estimators.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from hilloc.estimators.correspondence import prune
from hilloc.estimators.motion import OmnidirectionalMotion

# The single-robot update's geometry of one detection (eq. 13, 17, 18), shared so that both
# rest on the same proofs (docs/soundness.md).
from hilloc.estimators.set_theoretic import _distance_bounds, _max_distance, _measured_direction
from hilloc.estimators.types import Detection, SensorModel, SensorState
from hilloc.geometry import FULL_CIRCLE, ConvexPolygon, bearing_range, hull_of


@dataclass(frozen=True)
class Body:
    """One tracked robot: the name of its rigid body (for ground truth), its bar's speed
    bound and the radius of the robot around the bar."""

    name: str
    max_speed_mps: float
    radius_m: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.max_speed_mps) and self.max_speed_mps >= 0):
            raise ValueError(f"Body {self.name!r}: max_speed_mps must be a finite speed >= 0, got {self.max_speed_mps}")
        if not (math.isfinite(self.radius_m) and self.radius_m >= 0):
            raise ValueError(f"Body {self.name!r}: radius_m must be a finite radius >= 0, got {self.radius_m}")


@dataclass(frozen=True)
class MultiRobotState:
    """The bars' sets, one per body, in the order of the bodies."""

    markers: tuple[ConvexPolygon, ...]
    bodies: tuple[Body, ...]

    def body(self, r: int, disk_vertices: int = 32) -> ConvexPolygon:
        """Robot r's extent: its bar's set grown by its radius."""
        radius = self.bodies[r].radius_m
        p = self.markers[r]
        return p + ConvexPolygon.disk((0.0, 0.0), radius, disk_vertices) if radius > 0 else p


@dataclass(frozen=True)
class MultiRobotStatus:
    """One update's outcome; ``ok`` False: a set came out empty or no matching was feasible
    (an assumption or a bound was violated), and the sets were left as they were.
    ``survivors[i][q]``: the robots detection q of sensor i may still be of (() = clutter)."""

    ok: bool
    emptied: str | None = None
    cause: str | None = None
    survivors: tuple[tuple[tuple[int, ...], ...], ...] = ()
    robot: int | None = None  # the robot whose set came out empty (None: no feasible assignment)


class MultiRobotTracker:
    """Guaranteed sets for several independently moving robots seen by the same sensors."""

    def __init__(
        self,
        initial: Sequence[ConvexPolygon],
        bodies: Sequence[Body],
        sensors: Sequence[SensorState],
        models: Sequence[SensorModel],
        passes: int = 2,
        max_vertices: int = 32,
        arc_step_rad: float = math.radians(3.0),
    ) -> None:
        if len(initial) != len(bodies) or not bodies:
            raise ValueError(f"MultiRobotTracker: {len(initial)} initial sets for {len(bodies)} bodies")
        if len(sensors) != len(models):
            raise ValueError(f"MultiRobotTracker: {len(sensors)} sensors but {len(models)} models")
        self.bodies = tuple(bodies)
        self.sensors = tuple(sensors)
        self.models = tuple(models)
        self.passes = passes
        self.max_vertices = max_vertices
        self.arc_step_rad = arc_step_rad
        self._motions = tuple(OmnidirectionalMotion(b.max_speed_mps) for b in bodies)
        self._markers = tuple(initial)

    @property
    def state(self) -> MultiRobotState:
        return MultiRobotState(self._markers, self.bodies)

    def reinitialize(self, r: int, initial: ConvexPolygon) -> None:
        """Start robot r over from ``initial`` (e.g. the test field after an empty set)."""
        markers = list(self._markers)
        markers[r] = initial
        self._markers = tuple(markers)

    def restore(self, state: MultiRobotState) -> None:
        """Put back sets saved from ``state`` (a late fold-in that did not work out)."""
        self._markers = tuple(state.markers)

    def intersect_markers(self, sets: Sequence[ConvexPolygon], cause: str) -> MultiRobotStatus:
        """Intersect every robot's set with another outer set of it; on an empty one, report
        and leave the sets as they were."""
        new = tuple(p & q for p, q in zip(self._markers, sets, strict=True))
        for r, p in enumerate(new):
            if p.is_empty:
                return MultiRobotStatus(False, f"robot {self.bodies[r].name}", cause, robot=r)
        self._markers = new
        return MultiRobotStatus(True)

    def predict(self, dt_s: float) -> None:
        """Each bar moves at most its own v_max * dt (Sec. 6.5, per body)."""
        if not (math.isfinite(dt_s) and dt_s >= 0):
            raise ValueError(f"predict: dt_s must be a finite time >= 0, got {dt_s}")
        moved = (m.propagate((p,), FULL_CIRCLE, dt_s)[0][0] for m, p in zip(self._motions, self._markers, strict=True))
        self._markers = tuple(moved)

    def update(self, detections_by_sensor: Mapping[int, Sequence[Detection]]) -> MultiRobotStatus:
        """Intersect every robot's set with what the sensors' detections allow (eq. 17-21 across
        bodies), ``passes`` times (a set shrunk by one sensor prunes the others' pairs)."""
        markers = list(self._markers)
        survivors: dict[int, tuple[tuple[int, ...], ...]] = {}
        for _ in range(self.passes):
            for i, dets in sorted(detections_by_sensor.items()):
                if not dets:
                    continue
                outcome = self._update_with_sensor(i, list(dets), markers)
                if isinstance(outcome, MultiRobotStatus):
                    return outcome  # the sets are left as they were
                survivors[i] = outcome
        self._markers = tuple(markers)
        return MultiRobotStatus(True, survivors=tuple(survivors[i] for i in sorted(survivors)))

    def _update_with_sensor(self, i: int, dets: list[Detection], markers: list[ConvexPolygon]):
        model, sensor = self.models[i], self.sensors[i]
        bearings_to = [bearing_range(sensor.position, p) for p in markers]
        directions = [_measured_direction(d, sensor.heading, model) for d in dets]
        candidates = []
        for det, direction in zip(dets, directions, strict=True):
            e_r = det.widened_bounds(model.bearing_bound_rad, model.range_bound_m)[1]
            row = []
            for r, p in enumerate(markers):
                plausible = direction.intersection(bearings_to[r]) is not None
                if plausible and e_r is not None and det.range_m is not None:
                    near, far = _distance_bounds(sensor.position, p)
                    plausible = det.range_m - e_r <= far and det.range_m + e_r >= near
                row.append(plausible)
            candidates.append(row)
        corr = prune(candidates, len(markers), model.clutter, model.all_markers_detected)
        if corr is None:
            cause = f"no feasible assignment of {len(dets)} detections to {len(markers)} robots"
            return MultiRobotStatus(False, f"sensor {i} correspondence", cause)
        for r in range(len(markers)):
            if not corr.marker_certain[r]:
                continue
            parts = []
            for q, det in enumerate(dets):
                if r not in corr.survivors[q]:
                    continue
                bearings = directions[q].intersection(bearings_to[r])
                if bearings is None:
                    continue
                e_r = det.widened_bounds(model.bearing_bound_rad, model.range_bound_m)[1]
                if e_r is not None and det.range_m is not None:
                    r_min, r_max = det.range_m - e_r, det.range_m + e_r
                else:
                    r_min, r_max = 0.0, _max_distance(sensor.position, markers[r])
                sector = ConvexPolygon.annular_sector((0.0, 0.0), r_min, r_max, bearings, self.arc_step_rad)
                parts.append(markers[r] & (sensor.position + sector))
            new = hull_of(parts)
            if new.is_empty:
                return MultiRobotStatus(False, f"robot {self.bodies[r].name}", f"sensor {i}'s detections", robot=r)
            markers[r] = new.simplify_outer(self.max_vertices) if len(new) > self.max_vertices else new
        return corr.survivors

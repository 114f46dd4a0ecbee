"""The set-theoretic localizer of Li et al. 2023 (Sections 5.1-5.6, Appendix B).

The state is a collection of sets that contain the truth: marker sets P_j,
sensor position sets L_xy,i and heading arcs L_theta,i, the body set P_xy
and the heading arc P_theta. ``predict`` propagates them through a motion
model (eq. 6, 7); ``update`` intersects them with what each sensor's
detections allow (eq. 8-13 and Sec. 5.5, with latent correspondence eq.
17-21), refines them by the rigid-body distances (eq. 14) and rebuilds body
and heading (eq. 15, 16), repeating until no set shrinks by more than a
fraction. Every set operation is an outer approximation (see
``hilloc.geometry``), so Proposition 1 holds: if the true state is in the
sets before a step and every noise is inside its bound, it is in them after.

Two sound tightenings beyond the paper: the sector of a detection is cut
to the bearings that the current sets allow (``bearing_range`` of the two
sets), which keeps its convex hull close to the curved sector; and the
unions over correspondences are computed pairwise, never by enumerating
matchings (``hilloc.estimators.correspondence``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

from hilloc.estimators.correspondence import Correspondence, prune
from hilloc.estimators.motion import MotionModel
from hilloc.estimators.types import (
    Detection,
    LocalizerState,
    RobotGeometry,
    SensorModel,
    SensorState,
    StepStatus,
)
from hilloc.geometry import FULL_CIRCLE, Arc, ConvexPolygon, Interval, bearing_range, hull_of, hull_of_arcs


@dataclass(frozen=True)
class LocalizerConfig:
    """Options of the update; none of them affects soundness (every set stays outer).

    One changes what is estimated (the structure of the problem): ``update_sensors``
    refines L_theta,i and L_xy,i from the detections; False holds them fixed at their initial
    sets (Li et al.'s eq. 8-12 are skipped, only the markers are updated).

    The rest trade time for tightness: the update repeats until no set shrinks by more than
    ``shrink_tolerance`` (relative area or width) or ``max_iterations`` passes; within it, a
    sensor's pass is repeated only when a set it reads has shrunk since its last one. Sets
    are kept to at most ``max_vertices`` vertices by outer simplification. Arcs of sectors
    are cut into pieces of at most ``arc_step_rad``; the body disk (eq. 15) has
    ``body_disk_vertices`` vertices.
    """

    update_sensors: bool = True
    max_iterations: int = 10
    shrink_tolerance: float = 0.05
    max_vertices: int = 32
    arc_step_rad: float = math.radians(3.0)
    body_disk_vertices: int = 32

    def __post_init__(self) -> None:
        if self.max_iterations < 1:
            raise ValueError(f"LocalizerConfig.max_iterations must be >= 1, got {self.max_iterations}")
        if not 0 <= self.shrink_tolerance < 1:
            raise ValueError(f"LocalizerConfig.shrink_tolerance must be in [0, 1), got {self.shrink_tolerance}")
        if self.max_vertices < 4:
            raise ValueError(f"LocalizerConfig.max_vertices must be >= 4, got {self.max_vertices}")
        if not 0 < self.arc_step_rad <= math.pi / 2:
            raise ValueError(f"LocalizerConfig.arc_step_rad must be in (0, pi/2], got {self.arc_step_rad}")
        if self.body_disk_vertices < 3:
            raise ValueError(f"LocalizerConfig.body_disk_vertices must be >= 3, got {self.body_disk_vertices}")


class _Emptied(Exception):
    """Internal: a set became empty (carries the status fields)."""

    def __init__(self, emptied: str, cause: str) -> None:
        super().__init__(emptied, cause)
        self.emptied = emptied
        self.cause = cause


class SetTheoreticLocalizer:
    """Guaranteed localization from infrastructure sensors (Li et al. 2023).

    Usage, as with filterpy's filters::

        loc = SetTheoreticLocalizer(markers, sensors, models, geometry, motion)
        loc.predict(dt_s, control)
        status = loc.update({sensor_index: [Detection(...), ...], ...})
        loc.state.body  # P_xy, a ConvexPolygon that contains the robot
    """

    def __init__(
        self,
        markers: Sequence[ConvexPolygon],
        sensors: Sequence[SensorState],
        models: Sequence[SensorModel],
        geometry: RobotGeometry,
        motion: MotionModel,
        heading: Arc = FULL_CIRCLE,
        config: LocalizerConfig | None = None,
    ) -> None:
        if len(markers) != geometry.n_markers:
            raise ValueError(f"{len(markers)} marker sets given for a geometry of {geometry.n_markers} markers")
        if len(sensors) != len(models):
            raise ValueError(f"{len(sensors)} sensor states given for {len(models)} sensor models")
        for j, p in enumerate(markers):
            if p.is_empty:
                raise ValueError(f"initial set of marker {j} is empty")
        for i, s in enumerate(sensors):
            if s.position.is_empty:
                raise ValueError(f"initial position set of sensor {i} is empty")
        self.models = tuple(models)
        self.geometry = geometry
        self.motion = motion
        self.config = config or LocalizerConfig()
        self._markers = tuple(markers)
        self._sensors = tuple(sensors)
        self._heading = heading
        self._state = self._assemble(self._markers, self._sensors, heading)

    # ----- public interface ---------------------------------------------------------------
    @property
    def state(self) -> LocalizerState:
        """The current sets (immutable values)."""
        return self._state

    def predict(self, dt_s: float, control: tuple[float, ...] | None = None) -> None:
        """Propagate the marker sets and heading by ``dt_s`` seconds (eq. 6, 7)."""
        if not (dt_s >= 0 and math.isfinite(dt_s)):
            raise ValueError(f"predict needs a finite dt_s >= 0, got {dt_s}")
        markers, heading = self.motion.propagate(self._markers, self._heading, dt_s, control)
        self._markers = tuple(self._cap(p) for p in markers)
        self._heading = heading
        self._state = self._assemble(self._markers, self._sensors, heading)

    def intersect_markers(self, sets: Sequence[ConvexPolygon], cause: str) -> StepStatus:
        """Intersect each marker set with another set known to contain that marker (e.g. the
        same marker's set before a delayed measurement was folded in). On an empty result the
        state is left unchanged and the status names ``cause``."""
        if len(sets) != len(self._markers):
            raise ValueError(f"{len(sets)} sets given for {len(self._markers)} markers")
        markers = []
        for j, (p, q) in enumerate(zip(self._markers, sets, strict=True)):
            new = p & q
            if new.is_empty:
                return StepStatus(False, f"marker {j}", cause)
            markers.append(new)
        self._markers = tuple(self._cap(p) for p in markers)
        self._state = self._assemble(self._markers, self._sensors, self._heading)
        return StepStatus(True)

    def restore(self, state: LocalizerState) -> None:
        """Go back to an earlier state of this estimator (its sets stay valid for their time)."""
        self._markers, self._sensors, self._heading = state.markers, state.sensors, state.heading
        self._state = state

    def reinitialize(self, markers: Sequence[ConvexPolygon], heading: Arc = FULL_CIRCLE) -> None:
        """Start the marker sets over (after an assumption was violated); sensor sets are kept."""
        if len(markers) != len(self._markers) or any(p.is_empty for p in markers):
            raise ValueError(f"reinitialize needs {len(self._markers)} non-empty marker sets")
        self._markers, self._heading = tuple(markers), heading
        self._state = self._assemble(self._markers, self._sensors, heading)

    def update(self, detections_by_sensor: Mapping[int, Sequence[Detection]]) -> StepStatus:
        """Intersect the sets with what the detections allow, to a fixed point.

        ``detections_by_sensor`` maps a sensor index to that sensor's unordered detections
        (latent correspondence). On an empty set the state is left unchanged and the
        status names the set and the detection that emptied it.
        """
        for i, dets in detections_by_sensor.items():
            if not 0 <= i < len(self.models):
                raise ValueError(f"detections for sensor {i}, but there are {len(self.models)} sensors")
            if self.models[i].range_bound_m is not None and any(d.range_m is None for d in dets):
                raise ValueError(f"sensor {i} measures range, but a detection has range_m=None")
        markers = list(self._markers)
        sensors = list(self._sensors)
        heading = self._heading
        tol = self.config.shrink_tolerance
        work = {i: list(dets) for i, dets in detections_by_sensor.items() if dets}
        # A sensor's pass is repeated only if a set it reads shrank (by more than tol)
        # since its last pass: otherwise the pass would return the same sets.
        stale = dict.fromkeys(work, True)
        pairs_by_sensor: dict[int, int] = {}
        iterations = 0
        try:
            while iterations < self.config.max_iterations and any(stale.values()):
                iterations += 1
                pass_start_sizes = [p.area for p in markers]
                for i, dets in work.items():
                    if not stale[i]:
                        continue
                    marker_sizes = [p.area for p in markers]
                    own_before = _sensor_sizes(sensors[i])
                    pairs_by_sensor[i] = self._update_with_sensor(i, dets, markers, sensors)
                    stale[i] = _max_shrink(own_before, _sensor_sizes(sensors[i])) > tol
                    if _max_shrink(marker_sizes, [p.area for p in markers]) > tol:
                        for k in stale:
                            if k != i:
                                stale[k] = True
                marker_sizes = [p.area for p in markers]
                if iterations > 1 and _max_shrink(pass_start_sizes, marker_sizes) <= tol:
                    continue  # the markers hardly shrank: eq. (14)-(16) would return the same sets
                self._refine_rigid(markers)
                heading = self._heading_from_markers(markers, heading)
                if _max_shrink(marker_sizes, [p.area for p in markers]) > tol:
                    stale = dict.fromkeys(stale, True)
        except _Emptied as e:
            return StepStatus(False, e.emptied, e.cause, iterations, sum(pairs_by_sensor.values()))
        pairs = sum(pairs_by_sensor.values())
        self._markers = tuple(self._cap(p) for p in markers)
        self._sensors = tuple(replace(s, position=self._cap(s.position)) for s in sensors)
        self._heading = heading
        self._state = self._assemble(self._markers, self._sensors, heading)
        return StepStatus(True, iterations=iterations, candidate_pairs=pairs)

    # ----- the steps ----------------------------------------------------------------------
    def _update_with_sensor(
        self, i: int, dets: list[Detection], markers: list[ConvexPolygon], sensors: list[SensorState]
    ) -> int:
        """One pass of eq. (17)-(21) for sensor i; returns the surviving candidate count."""
        model = self.models[i]
        position, heading = sensors[i].position, sensors[i].heading
        # Bearings from L_xy,i to each P_j (eq. 9). The sensor updates below only shrink
        # L_xy,i, so these stay valid (outer) for the whole pass.
        bearings_to = [bearing_range(position, p) for p in markers]
        corr = self._correspond(i, dets, markers, position, heading, bearings_to)
        if self.config.update_sensors:
            heading = self._update_sensor_heading(i, dets, corr, bearings_to, heading)
            position = self._update_sensor_position(i, dets, corr, bearings_to, markers, position, heading)
            sensors[i] = SensorState(position, heading)
        for j in range(len(markers)):
            if not corr.marker_certain[j]:
                continue
            parts = []
            for q, det in enumerate(dets):
                if j not in corr.survivors[q]:
                    continue
                # eq. (13)/(21), angles cut to the bearings that L_xy,i and P_j allow.
                bearings = _measured_direction(det, heading, model).intersection(bearings_to[j])
                if bearings is None:
                    continue
                sector = self._sector(det, model, bearings, position, markers[j])
                parts.append(markers[j] & (position + sector))
            new = hull_of(parts)
            if new.is_empty:
                raise _Emptied(f"marker {j}", f"sensor {i} detections {_describe(dets)}")
            markers[j] = new
        return corr.pair_count

    def _correspond(
        self,
        i: int,
        dets: list[Detection],
        markers: list[ConvexPolygon],
        position: ConvexPolygon,
        heading: Arc,
        bearings_to: list[Arc],
    ) -> Correspondence:
        """Candidates by a relaxation of eq. (17)-(18), pruned to the pairs some feasible
        matching uses.

        (17) asks whether P_j meets L_xy,i (+) P'_M. Two necessary conditions stand in for it:
        the measured bearings meet the bearings from L_xy,i to P_j, and the measured range
        interval meets the distances between their bounding boxes. Passing more candidates
        than (17) is sound (the unions only grow) and saves a polygon intersection per pair.
        """
        model = self.models[i]
        if len(markers) == 1 and not model.clutter:
            # Every detection must be of the one marker: the test could only find an empty
            # set earlier, which the update reports anyway.
            return self._checked(i, dets, prune([[True]] * len(dets), 1))
        distances = [_distance_bounds(position, p) for p in markers]
        candidates = []
        for det in dets:
            direction = _measured_direction(det, heading, model)
            e_r = det.widened_bounds(model.bearing_bound_rad, model.range_bound_m)[1]
            row = []
            for j in range(len(markers)):
                plausible = direction.intersection(bearings_to[j]) is not None
                if plausible and e_r is not None and det.range_m is not None:
                    near, far = distances[j]
                    plausible = det.range_m - e_r <= far and det.range_m + e_r >= near
                row.append(plausible)
            candidates.append(row)
        corr = prune(candidates, len(markers), model.clutter, model.all_markers_detected)
        return self._checked(i, dets, corr)

    @staticmethod
    def _checked(i: int, dets: list[Detection], corr: Correspondence | None) -> Correspondence:
        if corr is None:
            raise _Emptied(f"sensor {i} correspondence", f"no feasible matching for detections {_describe(dets)}")
        return corr

    def _update_sensor_heading(
        self,
        i: int,
        dets: list[Detection],
        corr: Correspondence,
        bearings_to: list[Arc],
        heading: Arc,
    ) -> Arc:
        """L_theta,i by eq. (8)-(9) with the unions of eq. (19)."""
        model = self.models[i]
        for q, det in enumerate(dets):
            if not corr.detection_certain[q]:
                continue
            e_a = det.widened_bounds(model.bearing_bound_rad, model.range_bound_m)[0]
            arcs = []
            for j in corr.survivors[q]:
                beta = bearings_to[j]
                if beta.is_full:
                    arcs = []
                    break
                arcs.append(beta.shift(Interval(-det.bearing_rad - e_a, -det.bearing_rad + e_a)))
            if not arcs:
                continue
            new = heading.intersection(hull_of_arcs(arcs))
            if new is None:
                raise _Emptied(f"sensor {i} heading", f"detection {q} {_describe([det])}")
            heading = new
        return heading

    def _update_sensor_position(
        self,
        i: int,
        dets: list[Detection],
        corr: Correspondence,
        bearings_to: list[Arc],
        markers: list[ConvexPolygon],
        position: ConvexPolygon,
        heading: Arc,
    ) -> ConvexPolygon:
        """L_xy,i by eq. (10), (12) with the unions of eq. (20)."""
        model = self.models[i]
        for q, det in enumerate(dets):
            if not corr.detection_certain[q]:
                continue
            parts = []
            toward_sensor = _measured_direction(det, heading, model).shift(math.pi)
            for j in corr.survivors[q]:
                # Directions from P_j back to L_xy,i are those from L_xy,i to P_j, turned by pi.
                bearings = toward_sensor.intersection(bearings_to[j].shift(math.pi))
                if bearings is None:
                    continue
                r_min, r_max = self._radii(det, model, markers[j], position)
                if _inside_a_translate(position, markers[j], bearings, r_min, r_max):
                    # L_xy,i lies in P_j (+) sector: this part is L_xy,i itself, and so is the
                    # hull of the parts (each lies in L_xy,i). Nothing to compute.
                    parts = [position]
                    break
                sector = ConvexPolygon.annular_sector((0.0, 0.0), r_min, r_max, bearings, self.config.arc_step_rad)
                parts.append(position & (markers[j] + sector))
            new = hull_of(parts)
            if new.is_empty:
                raise _Emptied(f"sensor {i} position", f"detection {q} {_describe([det])}")
            position = new
        return position

    def _refine_rigid(self, markers: list[ConvexPolygon]) -> None:
        """Eq. (14), tightened: ||p_a - p_b|| = r_ab exactly, in a direction the two sets
        allow, so P_a lies in P_b (+) (the arc of radius r_ab over those directions). The
        paper's disk B2(r_ab) contains that arc, so this is at least as tight and as sound."""
        n = len(markers)
        step = self.config.arc_step_rad
        for a in range(n):
            for b in range(a + 1, n):
                r = self.geometry.distance(a, b)
                for s, t in ((a, b), (b, a)):
                    directions = bearing_range(markers[t], markers[s])
                    arc = ConvexPolygon.annular_sector((0.0, 0.0), r, r, directions, step)
                    new = markers[s] & (markers[t] + arc)
                    if new.is_empty:
                        raise _Emptied(f"marker {s}", f"rigid distance {r:.3f} m to marker {t}")
                    markers[s] = new

    def _heading_from_markers(self, markers: list[ConvexPolygon], heading: Arc) -> Arc:
        """Eq. (16): the direction from marker i to j is p_theta + Delta theta_ij."""
        n = len(markers)
        for a in range(n):
            for b in range(a + 1, n):
                beta = bearing_range(markers[a], markers[b])
                if beta.is_full:
                    continue
                new = heading.intersection(beta.shift(-self.geometry.direction(a, b)))
                if new is None:
                    raise _Emptied("robot heading", f"bearing from marker {a} to marker {b}")
                heading = new
        return heading

    # ----- helpers ------------------------------------------------------------------------
    def _sector(
        self, det: Detection, model: SensorModel, bearings: Arc, origin_set: ConvexPolygon, target_set: ConvexPolygon
    ) -> ConvexPolygon:
        """The (annular) sector of Fig. 5 relative to the origin, as an outer polygon.

        For angle-only sensors the cone is cut at the largest distance between the two sets,
        which loses nothing of their Minkowski combination.
        """
        r_min, r_max = self._radii(det, model, origin_set, target_set)
        return ConvexPolygon.annular_sector((0.0, 0.0), r_min, r_max, bearings, self.config.arc_step_rad)

    @staticmethod
    def _radii(
        det: Detection, model: SensorModel, origin_set: ConvexPolygon, target_set: ConvexPolygon
    ) -> tuple[float, float]:
        """The sector's radii: the measured range +- e_r, or (angle-only) 0 to the largest
        distance between the two sets."""
        e_r = det.widened_bounds(model.bearing_bound_rad, model.range_bound_m)[1]
        if e_r is not None and det.range_m is not None:
            return det.range_m - e_r, det.range_m + e_r
        return 0.0, _max_distance(origin_set, target_set)

    def _cap(self, p: ConvexPolygon) -> ConvexPolygon:
        return p.simplify_outer(self.config.max_vertices) if len(p) > self.config.max_vertices else p

    def _assemble(
        self, markers: tuple[ConvexPolygon, ...], sensors: tuple[SensorState, ...], heading: Arc
    ) -> LocalizerState:
        return LocalizerState(markers, sensors, heading, self.geometry.body_radius_m, self.config.body_disk_vertices)


def _measured_direction(det: Detection, heading: Arc, model: SensorModel) -> Arc:
    """World directions alpha + L_theta +- e_a consistent with a bearing (eq. 13, 18), e_a
    widened by the detection's motion slack."""
    e_a = det.widened_bounds(model.bearing_bound_rad, model.range_bound_m)[0]
    return heading.shift(Interval(det.bearing_rad - e_a, det.bearing_rad + e_a))


#: Margin of ``_inside_a_translate``'s float tests, relative to the coordinates' size: ~1e7
#: times the few-ulp error of a difference, a product with a unit vector and a hypot.
_INSIDE_MARGIN = 1e-9


def _inside_a_translate(inner: ConvexPolygon, base: ConvexPolygon, bearings: Arc, r_min: float, r_max: float) -> bool:
    """True only if ``inner`` lies in b + K for a vertex b of ``base``, K the convex part
    wedge(bearings) & disk(r_max) & {x : <x, u_mid> >= r_min} of the annular sector
    {rho (cos phi, sin phi) : r_min <= rho <= r_max, phi in bearings} (width < pi/2).

    Then inner lies in base (+) S for every outer polygon S of that sector (b is in base; K
    is in the sector, as |x| >= <x, u_mid>), so ``inner & (base + S)`` is ``inner``. Every
    vertex of ``inner`` is tested against K's four sides with a margin of ``_INSIDE_MARGIN``
    times (1 + the largest coordinate), far above the rounding of the float tests; K convex,
    the vertices inside give the polygon inside. May say False when True would hold.
    """
    if bearings.width >= math.pi / 2 or r_max <= max(r_min, 0.0):
        return False
    pts, candidates = inner.points, base.points
    if not pts or not candidates:
        return False
    mid = bearings.lo + bearings.width / 2
    ux, uy = math.cos(mid), math.sin(mid)
    ax, ay = math.cos(bearings.lo), math.sin(bearings.lo)
    bx, by = math.cos(bearings.hi), math.sin(bearings.hi)
    # The vertex of base nearest to where inner's centre would be seen from mid-range.
    cx = sum(x for x, _ in pts) / len(pts)
    cy = sum(y for _, y in pts) / len(pts)
    reach = (max(r_min, 0.0) + r_max) / 2
    ix, iy = cx - reach * ux, cy - reach * uy
    ox, oy = min(candidates, key=lambda v: (v[0] - ix) ** 2 + (v[1] - iy) ** 2)
    size = 1.0 + max(abs(ox), abs(oy), max(max(abs(x), abs(y)) for x, y in pts))
    margin = _INSIDE_MARGIN * size
    for x, y in pts:
        vx, vy = x - ox, y - oy
        if (vx * ux + vy * uy < r_min + margin or math.hypot(vx, vy) > r_max - margin
                or ax * vy - ay * vx < margin or vx * by - vy * bx < margin):  # fmt: skip
            return False
    return True


def _distance_bounds(a: ConvexPolygon, b: ConvexPolygon) -> tuple[float, float]:
    """Bounds (below, above) on the distances between points of a and b, from their boxes."""
    ax0, ay0, ax1, ay1 = a.bounds
    bx0, by0, bx1, by1 = b.bounds
    gap_x = max(0.0, bx0 - ax1, ax0 - bx1)
    gap_y = max(0.0, by0 - ay1, ay0 - by1)
    span_x = max(ax1 - bx0, bx1 - ax0)
    span_y = max(ay1 - by0, by1 - ay0)
    return math.hypot(gap_x, gap_y) * (1 - 1e-12), math.hypot(span_x, span_y) * (1 + 1e-12)


def _max_distance(a: ConvexPolygon, b: ConvexPolygon) -> float:
    far = max(math.hypot(px - qx, py - qy) for px, py in a.points for qx, qy in b.points)
    return far * (1 + 1e-12) + 1e-9


def _sensor_sizes(sensor: SensorState) -> list[float]:
    return [sensor.position.area, sensor.heading.width]


def _max_shrink(before: list[float], after: list[float]) -> float:
    shrink = 0.0
    for b, a in zip(before, after, strict=True):
        if b > 0:
            shrink = max(shrink, (b - a) / b)
    return shrink


def _describe(dets: Sequence[Detection]) -> str:
    return ", ".join(
        f"(bearing {math.degrees(d.bearing_rad):.2f} deg"
        + (f", range {d.range_m:.3f} m)" if d.range_m is not None else ")")
        for d in dets
    )

"""Values shared by every estimator: detections, sensor models, robot geometry, step status."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

from hilloc.geometry import Arc, ConvexPolygon, hull_of


@dataclass(frozen=True, slots=True)
class Detection:
    """One detection of an unidentified marker, in the sensor's frame.

    ``bearing_rad`` is counter-clockwise from the sensor's heading; ``range_m`` is None for
    angle-only sensors (monocular cameras). ``motion_slack_m``: how far the marker may have
    moved between the detection and the time of the update it is used in (e.g. v_max times
    the time between them, when several detections at spread times update the sets at
    once); the update widens this detection's bounds to cover it (``widened_bounds``).
    """

    bearing_rad: float
    range_m: float | None = None
    motion_slack_m: float = 0.0

    def __post_init__(self) -> None:
        if not math.isfinite(self.bearing_rad):
            raise ValueError(f"Detection.bearing_rad must be finite, got {self.bearing_rad}")
        if self.range_m is not None and not (math.isfinite(self.range_m) and self.range_m >= 0):
            raise ValueError(f"Detection.range_m must be a finite distance >= 0, got {self.range_m}")
        if not (math.isfinite(self.motion_slack_m) and self.motion_slack_m >= 0):
            raise ValueError(f"Detection.motion_slack_m must be a finite distance >= 0, got {self.motion_slack_m}")

    def widened_bounds(self, bearing_bound_rad: float, range_bound_m: float | None) -> tuple[float, float | None]:
        """(e_a, e_r) that bound this detection's errors about the marker *at the update's
        time*, given the sensor's bounds about the marker at the detection's time.

        A marker that moved by at most s from m' to m is at a distance within s of |m' - l|
        and, seen from l, in a direction within asin(s / |m' - l|) of m' (|m' - l| > s); the
        measured range bounds |m' - l| >= range_m - e_r. Without a range (or too close for
        that bound) the bearing is unconstrained: e_a = pi. Rounded outward.
        """
        s = self.motion_slack_m
        if s == 0.0:
            return bearing_bound_rad, range_bound_m
        e_r = None if range_bound_m is None else math.nextafter(range_bound_m + s, math.inf)
        if self.range_m is None or range_bound_m is None:
            return math.pi, e_r
        nearest = math.nextafter(self.range_m - range_bound_m, -math.inf)
        if nearest <= s:
            return math.pi, e_r
        turn = math.asin(min(1.0, math.nextafter(s / nearest, math.inf)))
        return min(math.pi, math.nextafter(math.nextafter(bearing_bound_rad + turn, math.inf), math.inf)), e_r


@dataclass(frozen=True, slots=True)
class SensorModel:
    """A sensor's noise bounds and what its detector promises (Li et al. 2023, eq. 5).

    ``bearing_bound_rad`` is e_a and ``range_bound_m`` is e_r (None: angle-only sensor).
    Every sensor has its own bounds. ``clutter``: detections may be of no marker at all;
    ``all_markers_detected``: every marker appears among this sensor's detections. The
    paper assumes neither (no clutter, markers may be missed).
    """

    bearing_bound_rad: float
    range_bound_m: float | None = None
    clutter: bool = False
    all_markers_detected: bool = False

    def __post_init__(self) -> None:
        if not (self.bearing_bound_rad >= 0 and self.bearing_bound_rad < math.pi / 2):
            raise ValueError(f"SensorModel.bearing_bound_rad must be in [0, pi/2), got {self.bearing_bound_rad}")
        if self.range_bound_m is not None and not self.range_bound_m >= 0:
            raise ValueError(f"SensorModel.range_bound_m must be >= 0, got {self.range_bound_m}")
        if self.clutter and not self.all_markers_detected:
            # With clutter and possible misses no detection is ever known to be a marker.
            raise ValueError("SensorModel: clutter=True needs all_markers_detected=True, else no update is possible")


@dataclass(frozen=True, slots=True)
class SensorState:
    """Uncertainty of one stationary sensor: position set L_xy,i and heading arc L_theta,i."""

    position: ConvexPolygon
    heading: Arc


@dataclass(frozen=True, slots=True)
class RobotGeometry:
    """Markers rigidly fixed on the robot and the robot's extent.

    ``marker_offsets_m``: each marker's (x forward, y left) in the body frame, from the
    reference point (the rear-axle centre for the bicycle model, the centre of an
    omnidirectional robot). The body is assumed to lie in the hull of the markers grown by
    ``body_radius_m`` (eq. 15; Sec. 6.5 uses one central marker and the body disk).
    """

    marker_offsets_m: tuple[tuple[float, float], ...] = ((0.0, 0.0),)
    body_radius_m: float = 0.0

    def __post_init__(self) -> None:
        if not self.marker_offsets_m:
            raise ValueError("RobotGeometry needs at least one marker")
        if self.body_radius_m < 0:
            raise ValueError(f"RobotGeometry.body_radius_m must be >= 0, got {self.body_radius_m}")

    @property
    def n_markers(self) -> int:
        return len(self.marker_offsets_m)

    def distance(self, i: int, j: int) -> float:
        """r_ij of eq. (14)."""
        (xi, yi), (xj, yj) = self.marker_offsets_m[i], self.marker_offsets_m[j]
        return math.hypot(xj - xi, yj - yi)

    def direction(self, i: int, j: int) -> float:
        """Delta theta_ij of eq. (16): the body-frame angle of the vector from marker i to j."""
        (xi, yi), (xj, yj) = self.marker_offsets_m[i], self.marker_offsets_m[j]
        return math.atan2(yj - yi, xj - xi)


@dataclass(frozen=True)
class LocalizerState:
    """The sets that contain the truth: markers P_j, sensors L_i, heading P_theta, and the
    body P_xy (eq. 15: hull of the marker sets grown by the body radius; computed on first
    use, since a loop that predicts and updates needs it once per step)."""

    markers: tuple[ConvexPolygon, ...]
    sensors: tuple[SensorState, ...]
    heading: Arc
    body_radius_m: float = 0.0
    body_disk_vertices: int = 32

    @cached_property
    def body(self) -> ConvexPolygon:
        body = hull_of(self.markers)
        if self.body_radius_m > 0:
            body = body + ConvexPolygon.disk((0.0, 0.0), self.body_radius_m, self.body_disk_vertices)
        return body


@dataclass(frozen=True, slots=True)
class StepStatus:
    """The outcome of one update.

    ``ok`` is False when a set came out empty: a bound or an assumption was violated.
    ``emptied`` names the set (e.g. "marker 0", "sensor 2 heading") and ``cause`` the
    measurement that emptied it; the estimator's state is then left as it was before the
    update, for the caller to decide (report, re-initialise).
    """

    ok: bool
    emptied: str | None = None
    cause: str | None = None
    iterations: int = 0
    candidate_pairs: int = 0

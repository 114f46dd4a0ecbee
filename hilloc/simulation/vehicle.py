"""A car-like robot with identical markers among angle(+range) sensors (Li et al. 2023, Sec. 6).

The truth follows the discrete bicycle model (eq. 3) under a control whose
applied speed and steering differ from the commanded ones by bounded noise;
each sensor reports the markers in its field of view as an unordered,
shuffled list (latent correspondence). Used by the tests and benchmarks; the
full valet evaluation builds on it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from hilloc.estimators import (
    BicycleMotion,
    Detection,
    LocalizerConfig,
    RobotGeometry,
    SensorModel,
    SensorState,
    SetTheoreticLocalizer,
)
from hilloc.geometry import Arc, ConvexPolygon
from hilloc.simulation.world import NoiseMode, Pose2D, bicycle_step, detect, draw_noise, in_field_of_view


@dataclass
class VehicleScenario:
    """Truth, sensors and noise of one simulated run; ``localizer()`` builds the estimator."""

    sensors: tuple[Pose2D, ...]
    geometry: RobotGeometry
    start: Pose2D
    wheelbase_m: float = 2.1
    dt_s: float = 0.5
    speed_bound_mps: float = 0.1
    steering_bound_rad: float = math.radians(0.5)
    bearing_bound_rad: float = math.radians(1.0)
    range_bound_m: float | None = 0.1
    fov_rad: float = math.radians(70.0)
    max_range_m: float = 20.0
    noise: NoiseMode = "uniform"
    seed: int = 0
    #: Half-widths of the initial sets: marker boxes, sensor position boxes, sensor heading arcs.
    marker_half_width_m: float = 0.5
    sensor_half_width_m: float = 0.05
    sensor_heading_half_width_rad: float = math.radians(1.0)
    pose: Pose2D = field(init=False)
    true_sensors: tuple[Pose2D, ...] = field(init=False)
    rng: np.random.Generator = field(init=False)

    def __post_init__(self) -> None:
        self.rng = np.random.default_rng(self.seed)
        self.pose = self.start
        # The true sensor poses lie anywhere in the initial sets, not at their centres.
        self.true_sensors = tuple(
            Pose2D(
                s.x + self.rng.uniform(-self.sensor_half_width_m, self.sensor_half_width_m),
                s.y + self.rng.uniform(-self.sensor_half_width_m, self.sensor_half_width_m),
                s.heading + self.rng.uniform(-self.sensor_heading_half_width_rad, self.sensor_heading_half_width_rad),
            )
            for s in self.sensors
        )
        self._marker_offsets = [tuple(self.rng.uniform(-1, 1, 2) * self.marker_half_width_m) for _ in self.markers()]

    def markers(self) -> list[tuple[float, float]]:
        """True marker positions now."""
        return [self.pose.point(m) for m in self.geometry.marker_offsets_m]

    def localizer(self, config: LocalizerConfig | None = None) -> SetTheoreticLocalizer:
        """The estimator, with initial sets that contain (but are not centred on) the truth."""
        w, u = self.marker_half_width_m, self.sensor_half_width_m
        markers = [
            ConvexPolygon.box(x - w + dx, y - w + dy, x + w + dx, y + w + dy)
            for (x, y), (dx, dy) in zip(self.markers(), self._marker_offsets, strict=True)
        ]
        sensors = [
            SensorState(
                ConvexPolygon.box(s.x - u, s.y - u, s.x + u, s.y + u),
                Arc.around(s.heading, self.sensor_heading_half_width_rad),
            )
            for s in self.sensors
        ]
        model = SensorModel(self.bearing_bound_rad, self.range_bound_m)
        motion = BicycleMotion(self.wheelbase_m, self.geometry, self.speed_bound_mps, self.steering_bound_rad)
        heading = Arc.around(self.pose.heading, math.radians(5.0))
        return SetTheoreticLocalizer(markers, sensors, [model] * len(sensors), self.geometry, motion, heading, config)

    def step(self, speed_mps: float, steering_rad: float) -> tuple[float, float]:
        """Advance the truth under noisy inputs; returns the commanded control for ``predict``."""
        v = speed_mps + draw_noise(self.rng, self.speed_bound_mps, self.noise)
        delta = steering_rad + draw_noise(self.rng, self.steering_bound_rad, self.noise)
        self.pose = bicycle_step(self.pose, v, delta, self.dt_s, self.wheelbase_m)
        return (speed_mps, steering_rad)

    def detections(self) -> dict[int, list[Detection]]:
        """Each sensor's shuffled detections of the markers it sees."""
        out: dict[int, list[Detection]] = {}
        for i, sensor in enumerate(self.true_sensors):
            seen = [
                detect(sensor, m, self.bearing_bound_rad, self.range_bound_m, self.rng, self.noise)
                for m in self.markers()
                if in_field_of_view(sensor, m, self.fov_rad, self.max_range_m)
            ]
            if seen:
                self.rng.shuffle(seen)
                out[i] = seen
        return out


def ring_of_sensors(count: int, centre: tuple[float, float], radius: float) -> tuple[Pose2D, ...]:
    """Sensors evenly spaced on a circle, each facing the centre."""
    poses = []
    for k in range(count):
        t = 2 * math.pi * k / count
        x, y = centre[0] + radius * math.cos(t), centre[1] + radius * math.sin(t)
        poses.append(Pose2D(x, y, math.atan2(centre[1] - y, centre[0] - x)))
    return tuple(poses)


def car_geometry(length_m: float = 4.0, width_m: float = 1.8, rear_overhang_m: float = 0.95) -> RobotGeometry:
    """Four markers at the corners of a car's body, offsets from the rear-axle centre."""
    back, front, half = -rear_overhang_m, length_m - rear_overhang_m, width_m / 2
    return RobotGeometry(((front, half), (back, half), (back, -half), (front, -half)))


def parking_lot_cameras() -> tuple[Pose2D, ...]:
    """21 cameras around a 50 m x 30 m lot, on its edges, looking inward."""
    poses = []
    for k in range(7):
        x = -21 + 7 * k
        poses.append(Pose2D(x, -15.0, math.pi / 2))
        poses.append(Pose2D(x, 15.0, -math.pi / 2))
    for k in range(4):
        y = -9 + 6 * k
        poses.append(Pose2D(-25.0, y, 0.0))
        poses.append(Pose2D(25.0, y, math.pi))
    poses.append(Pose2D(0.0, 0.0, math.pi / 2))  # a pillar camera in the middle
    return tuple(poses[:21])

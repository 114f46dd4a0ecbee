"""Simulated truth and bounded-noise measurements (pure functions, seeded generators).

This is the world the tests, the benchmarks and ``hilloc simulate`` share:
sensor poses, robot motion (omnidirectional with a speed bound, or the
discrete bicycle model of Li et al. 2023 eq. 3) and detections whose noise
is drawn anywhere inside its bounds ("uniform") or exactly at them
("extreme", the adversarial case).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from hilloc.estimators.types import Detection
from hilloc.geometry import wrap

NoiseMode = Literal["uniform", "extreme"]


@dataclass(frozen=True, slots=True)
class Pose2D:
    """A planar pose: position in metres, heading in radians counter-clockwise from +x."""

    x: float
    y: float
    heading: float

    def point(self, offset: Sequence[float]) -> tuple[float, float]:
        """World coordinates of a body-frame offset (x forward, y left)."""
        c, s = math.cos(self.heading), math.sin(self.heading)
        return (self.x + c * offset[0] - s * offset[1], self.y + s * offset[0] + c * offset[1])


def draw_noise(rng: np.random.Generator, bound: float, mode: NoiseMode) -> float:
    """A noise value with |w| <= bound: uniform inside, or +-bound exactly."""
    if mode == "uniform":
        return float(rng.uniform(-bound, bound))
    if mode == "extreme":
        return bound if rng.random() < 0.5 else -bound
    raise ValueError(f"noise mode must be 'uniform' or 'extreme', got {mode!r}")


def detect(
    sensor: Pose2D,
    marker: Sequence[float],
    bearing_bound_rad: float,
    range_bound_m: float | None,
    rng: np.random.Generator,
    mode: NoiseMode = "uniform",
) -> Detection:
    """The detection of a marker by a sensor, by the measurement model of eq. (5)."""
    dx, dy = marker[0] - sensor.x, marker[1] - sensor.y
    bearing = wrap(math.atan2(dy, dx) - sensor.heading + draw_noise(rng, bearing_bound_rad, mode))
    if range_bound_m is None:
        return Detection(bearing)
    rng_m = max(0.0, math.hypot(dx, dy) + draw_noise(rng, range_bound_m, mode))
    return Detection(bearing, rng_m)


def in_field_of_view(sensor: Pose2D, point: Sequence[float], fov_rad: float, max_range_m: float) -> bool:
    """Whether a point is within a sensor's field of view (centred on its heading) and range."""
    dx, dy = point[0] - sensor.x, point[1] - sensor.y
    if math.hypot(dx, dy) > max_range_m:
        return False
    return abs(wrap(math.atan2(dy, dx) - sensor.heading)) <= fov_rad / 2


def omni_walk(
    start: tuple[float, float],
    steps: int,
    dt_s: float,
    max_speed_mps: float,
    region: tuple[float, float, float, float],
    rng: np.random.Generator,
) -> np.ndarray:
    """Positions (steps + 1, 2) of a robot that wanders inside ``region`` at speeds up to
    (and often exactly) ``max_speed_mps``, turning smoothly and bouncing off the region's edges."""
    xmin, ymin, xmax, ymax = region
    pos = np.empty((steps + 1, 2))
    pos[0] = start
    direction = rng.uniform(-math.pi, math.pi)
    for k in range(steps):
        direction += rng.normal(0.0, 0.4)
        speed = max_speed_mps * (1.0 if rng.random() < 0.5 else rng.uniform(0.0, 1.0))
        step = speed * dt_s * np.array([math.cos(direction), math.sin(direction)])
        nxt = pos[k] + step
        if not (xmin <= nxt[0] <= xmax and ymin <= nxt[1] <= ymax):
            # Head back towards the region's centre instead.
            centre = np.array([(xmin + xmax) / 2, (ymin + ymax) / 2])
            direction = math.atan2(*(centre - pos[k])[::-1])
            nxt = pos[k] + speed * dt_s * np.array([math.cos(direction), math.sin(direction)])
        pos[k + 1] = nxt
    return pos


def bicycle_step(pose: Pose2D, speed_mps: float, steering_rad: float, dt_s: float, wheelbase_m: float) -> Pose2D:
    """One step of the discrete front-wheel bicycle model, Li et al. 2023 eq. (3)."""
    heading = pose.heading + speed_mps * dt_s / wheelbase_m * math.sin(steering_rad)
    x = pose.x + speed_mps * dt_s * math.cos(pose.heading) * math.cos(steering_rad)
    y = pose.y + speed_mps * dt_s * math.sin(pose.heading) * math.cos(steering_rad)
    return Pose2D(x, y, heading)

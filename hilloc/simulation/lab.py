"""The paper's lab (Li et al. 2023, Sec. 6.5) as the default simulated world.

Three RPLidar A1M8 lidars at fixed poses, one vertical bar at the centre of
an omnidirectional robot of radius 0.12 m that moves at up to 0.10 m/s, noise
bounds e_a = 8.05 deg and e_r = 0.073 m, one scan every 0.2 s.
"""

from __future__ import annotations

import math

from hilloc.estimators import (
    LocalizerConfig,
    OmnidirectionalMotion,
    RobotGeometry,
    SensorModel,
    SensorState,
    SetTheoreticLocalizer,
)
from hilloc.geometry import Arc, ConvexPolygon
from hilloc.simulation.world import Pose2D

LIDAR_POSES = (
    Pose2D(-0.603, -1.142, 0.536),
    Pose2D(0.888, -1.211, 2.457),
    Pose2D(0.191, 0.069, -1.617),
)
BEARING_BOUND_RAD = math.radians(8.05)
RANGE_BOUND_M = 0.073
MAX_SPEED_MPS = 0.10
ROBOT_RADIUS_M = 0.12
SCAN_PERIOD_S = 0.2
#: The 6 m x 6 m test field, centred on the lidars' centroid: (xmin, ymin, xmax, ymax).
FIELD_BOUNDS = (-2.84, -3.76, 3.16, 2.24)
#: Where the simulated robot drives: the area the three lidars surround.
DRIVE_REGION = (-0.25, -0.95, 0.55, -0.35)
#: How well the lidar poses are known: +-1 cm in x and y, +-0.5 deg in heading.
POSITION_UNCERTAINTY_M = 0.01
HEADING_UNCERTAINTY_RAD = math.radians(0.5)


def field() -> ConvexPolygon:
    return ConvexPolygon.box(*FIELD_BOUNDS)


def sensor_states(
    poses: tuple[Pose2D, ...] = LIDAR_POSES,
    position_uncertainty_m: float = POSITION_UNCERTAINTY_M,
    heading_uncertainty_rad: float = HEADING_UNCERTAINTY_RAD,
) -> tuple[SensorState, ...]:
    """Sensor sets centred on the given poses: boxes of +-position_uncertainty_m, arcs of
    +-heading_uncertainty_rad."""
    u = position_uncertainty_m
    return tuple(
        SensorState(
            ConvexPolygon.box(p.x - u, p.y - u, p.x + u, p.y + u), Arc.around(p.heading, heading_uncertainty_rad)
        )
        for p in poses
    )


def localizer(
    bearing_bounds_rad: tuple[float, ...] = (BEARING_BOUND_RAD,) * 3,
    range_bounds_m: tuple[float | None, ...] = (RANGE_BOUND_M,) * 3,
    config: LocalizerConfig | None = None,
    sensors: tuple[SensorState, ...] | None = None,
    initial_marker_set: ConvexPolygon | None = None,
) -> SetTheoreticLocalizer:
    """A localizer for the lab, its marker set starting as the whole field."""
    models = [SensorModel(e_a, e_r) for e_a, e_r in zip(bearing_bounds_rad, range_bounds_m, strict=True)]
    return SetTheoreticLocalizer(
        markers=[initial_marker_set or field()],
        sensors=sensors or sensor_states(),
        models=models,
        geometry=RobotGeometry(((0.0, 0.0),), ROBOT_RADIUS_M),
        motion=OmnidirectionalMotion(MAX_SPEED_MPS),
        config=config,
    )

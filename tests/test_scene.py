"""The emulated world both emulators share: a robot within its speed bound, rays that hit."""

import math

import numpy as np

from hilloc.simulation import lab
from hilloc.simulation.scene import Scene, chair_leg, lissajous
from hilloc.simulation.world import Pose2D


def test_robot_never_exceeds_v_max():
    path = lissajous((0.15, -0.65), (0.35, 0.25), lab.MAX_SPEED_MPS)
    t = np.linspace(0, 120, 24001)
    xy = np.array([(p.x, p.y) for p in map(path, t)])
    speed = np.hypot(*np.diff(xy, axis=0).T) / np.diff(t)
    assert speed.max() <= lab.MAX_SPEED_MPS * (1 + 1e-6)
    assert speed.max() > 0.9 * lab.MAX_SPEED_MPS  # and it does move at about v_max


def test_ray_cast_hits_walls_bar_and_clutter():
    scene = Scene(robot=lambda t: Pose2D(1.0, 0.0, 0.0), clutter=(chair_leg((0.0, 1.0)),))
    assert abs(scene.ray_cast((0.0, 0.0), 0.0, 0.0) - (1.0 - scene.bar_radius_m)) < 1e-12
    assert abs(scene.ray_cast((0.0, 0.0), math.pi / 2, 0.0) - (1.0 - 0.015)) < 1e-12
    assert abs(scene.ray_cast((0.0, 0.0), math.pi, 0.0) - 2.5) < 1e-12  # the wall at x = -2.5
    assert scene.ray_cast((0.0, 0.0), 0.0, 0.0, max_range_m=0.5) == math.inf

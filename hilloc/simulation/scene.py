"""The emulated lab: a room, the robot with its marker bar, clutter, all as functions of time.

One ``Scene`` feeds both device emulators (the lidars cast rays into it, the
motion-capture server reports its rigid bodies), so their data agree the way
real devices watching the same robot would. Time is in seconds on the
emulators' clock.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from hilloc.simulation import lab
from hilloc.simulation.world import Pose2D

Trajectory = Callable[[float], Pose2D]


def lissajous(
    centre: tuple[float, float], half_size: tuple[float, float], max_speed_mps: float, period_s: float = 60.0
) -> Trajectory:
    """A smooth closed path that reaches (but never exceeds) ``max_speed_mps``; the robot's
    heading turns slowly with time (an omnidirectional robot need not face where it goes)."""
    ax, ay = half_size
    w1 = 2 * math.pi / period_s
    w2 = 2 * w1
    # The fastest point of the path, found on a fine grid of one period (the speed is smooth):
    # scale time so that it is 0.999 v_max.
    t = [period_s * k / 20000 for k in range(20000)]
    fastest = max(math.hypot(ax * w1 * math.cos(w1 * s), ay * w2 * math.cos(w2 * s + 0.7)) for s in t)
    scale = 0.999 * max_speed_mps / fastest if fastest > 0 else 1.0
    w1, w2 = w1 * scale, w2 * scale

    def pose(t: float) -> Pose2D:
        return Pose2D(
            centre[0] + ax * math.sin(w1 * t), centre[1] + ay * math.sin(w2 * t + 0.7), 0.2 * math.sin(w1 * t)
        )

    return pose


@dataclass(frozen=True)
class Cylinder:
    """A vertical cylinder (marker bar, chair leg, person's leg) whose axis follows ``path``."""

    radius_m: float
    path: Trajectory


@dataclass
class Scene:
    """Walls (a polygon, CCW), the robot (trajectory, marker bar radius) and clutter."""

    room: Sequence[tuple[float, float]] = ((-2.5, -3.0), (3.0, -3.0), (3.0, 2.0), (-2.5, 2.0))
    robot: Trajectory = field(default_factory=lambda: lissajous((0.15, -0.65), (0.35, 0.25), lab.MAX_SPEED_MPS))
    bar_radius_m: float = 0.02
    robot_radius_m: float = lab.ROBOT_RADIUS_M
    clutter: tuple[Cylinder, ...] = ()
    others: tuple[Trajectory, ...] = ()  # more robots, each with a bar like the first one's

    def bar_centre(self, t: float) -> tuple[float, float]:
        p = self.robot(t)
        return (p.x, p.y)

    def robot_pose(self, k: int, t: float) -> Pose2D:
        """Robot k's pose: 0 is ``robot``, k > 0 is ``others[k - 1]``."""
        return self.robot(t) if k == 0 else self.others[k - 1](t)

    def cylinders(self, t: float) -> list[tuple[float, float, float]]:
        """(x, y, radius) of every cylinder at time t, the marker bar first, then the other
        robots' bars, then the clutter."""
        out = [(*self.bar_centre(t), self.bar_radius_m)]
        for path in self.others:
            p = path(t)
            out.append((p.x, p.y, self.bar_radius_m))
        for c in self.clutter:
            p = c.path(t)
            out.append((p.x, p.y, c.radius_m))
        return out

    def ray_cast(self, origin: tuple[float, float], direction_rad: float, t: float, max_range_m: float = 12.0) -> float:
        """Distance along the ray to the first surface, or inf beyond ``max_range_m``."""
        ox, oy = origin
        dx, dy = math.cos(direction_rad), math.sin(direction_rad)
        best = math.inf
        n = len(self.room)
        for k in range(n):
            ax, ay = self.room[k]
            bx, by = self.room[(k + 1) % n]
            ex, ey = bx - ax, by - ay
            denom = dx * ey - dy * ex
            if abs(denom) < 1e-12:
                continue
            s = ((ax - ox) * ey - (ay - oy) * ex) / denom
            u = ((ax - ox) * dy - (ay - oy) * dx) / denom
            if s > 0 and 0 <= u <= 1:
                best = min(best, s)
        for cx, cy, r in self.cylinders(t):
            fx, fy = ox - cx, oy - cy
            b = fx * dx + fy * dy
            c = fx * fx + fy * fy - r * r
            disc = b * b - c
            if disc >= 0:
                s = -b - math.sqrt(disc)
                if s > 0:
                    best = min(best, s)
        return best if best <= max_range_m else math.inf


#: Where the emulated lab's robots drive: (centre, half size) of each one's path; the first is
#: the default robot's (``Scene.robot``), the others keep clear of it and of the lidars.
ROBOT_REGIONS = (((0.15, -0.65), (0.35, 0.25)), ((1.5, -0.3), (0.3, 0.2)), ((-1.3, -0.4), (0.3, 0.2)),
                 ((0.2, -2.0), (0.3, 0.2)), ((0.2, 1.0), (0.3, 0.2)), ((1.6, -1.6), (0.3, 0.2)),
                 ((-1.3, -1.8), (0.3, 0.2)), ((1.6, 0.9), (0.3, 0.2)))  # fmt: skip


def robot_paths(n: int, max_speed_mps: float = lab.MAX_SPEED_MPS) -> tuple[Trajectory, ...]:
    """Paths of ``n`` robots (at most ``len(ROBOT_REGIONS)``), each in its own region."""
    if not 1 <= n <= len(ROBOT_REGIONS):
        raise ValueError(f"robots: expected 1 to {len(ROBOT_REGIONS)}, got {n}")
    return tuple(lissajous(c, h, max_speed_mps, period_s=60.0 + 9 * k) for k, (c, h) in enumerate(ROBOT_REGIONS[:n]))


def walking_person(start: tuple[float, float], end: tuple[float, float], period_s: float = 20.0) -> Cylinder:
    """A leg-sized cylinder pacing back and forth between two points."""

    def path(t: float) -> Pose2D:
        phase = 0.5 - 0.5 * math.cos(2 * math.pi * t / period_s)
        return Pose2D(start[0] + phase * (end[0] - start[0]), start[1] + phase * (end[1] - start[1]), 0.0)

    return Cylinder(0.06, path)


def chair_leg(at: tuple[float, float]) -> Cylinder:
    return Cylinder(0.015, lambda t: Pose2D(at[0], at[1], 0.0))

"""Motion propagation of marker sets (Li et al. 2023, Sec. 5.1 and 6.5).

A motion model maps the marker sets P_j(k) and heading arc P_theta(k) to
sets that contain every marker position reachable in ``dt`` under the
bounded inputs: P_j(k+1|k) = P_j(k) (+) D_j (+) B2(e_f) (eq. 6). Sensors are
stationary (eq. 7), so their sets are not touched here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

from hilloc.estimators.types import RobotGeometry
from hilloc.geometry import FULL_CIRCLE, Arc, ConvexPolygon, Interval
from hilloc.geometry import interval as iv
from hilloc.geometry.polygon import GUARD


class MotionModel(Protocol):
    """What the localizer needs from a motion model."""

    def propagate(
        self,
        markers: tuple[ConvexPolygon, ...],
        heading: Arc,
        dt_s: float,
        control: tuple[float, ...] | None,
    ) -> tuple[tuple[ConvexPolygon, ...], Arc]: ...


@dataclass(frozen=True)
class OmnidirectionalMotion:
    """Every marker moves at most ``max_speed_mps`` in any direction (Sec. 6.5).

    P_j grows by the disk of radius v_max * dt (the paper over-approximates it by the square
    B_inf; a circumscribed ``disk_vertices``-gon is tighter and still outer). With no yaw-rate
    bound the heading becomes unknown at every step; give ``max_yaw_rate_rps`` to keep it.
    No control input is used.
    """

    max_speed_mps: float
    max_yaw_rate_rps: float | None = None
    disk_vertices: int = 8

    def __post_init__(self) -> None:
        if not self.max_speed_mps >= 0:
            raise ValueError(f"OmnidirectionalMotion.max_speed_mps must be >= 0, got {self.max_speed_mps}")

    def propagate(self, markers, heading, dt_s, control=None):
        if dt_s == 0:
            return markers, heading
        step = ConvexPolygon.disk((0.0, 0.0), self.max_speed_mps * dt_s, self.disk_vertices)
        moved = tuple(p.minkowski(step) for p in markers)
        if self.max_yaw_rate_rps is None:
            return moved, FULL_CIRCLE
        turn = self.max_yaw_rate_rps * dt_s
        return moved, heading.shift(Interval(-turn, turn))


@dataclass(frozen=True)
class BicycleMotion:
    """Front-wheel bicycle kinematics with bounded speed and steering noise (eq. 3, 4, 6).

    control = (v_hat [m/s], delta_hat [rad]); |v - v_hat| <= ``speed_bound_mps`` (e_v),
    |delta - delta_hat| <= ``steering_bound_rad`` (e_delta), disturbance ball of radius
    ``disturbance_m`` (e_f). The heading advances by v dt sin(delta) / l (eq. 3).

    The displacement box D_x x D_y is evaluated by interval arithmetic over v, delta and
    p_theta in P_theta(k) on the *exact* displacement of a marker at body offset m under
    the discrete model (3):
        D = v dt cos(delta) (cos p_theta, sin p_theta) + R(p_theta + omega) m - R(p_theta) m,
    omega = v dt sin(delta) / l, written as -2|m| sin(omega/2) (sin, -cos)(p_theta + phi_m +
    omega/2) so that p_theta appears once per term. Eq. (4) of the paper is the first-order
    (velocity times dt) form of this displacement; it differs from what (3) produces by up to
    |m| omega^2 / 2 (8.6 cm for a valet-car corner at omega = 0.24 rad), which would break
    containment against a simulator of (3) with e_f = 0, as the paper's Sec. 6 sets it.
    """

    wheelbase_m: float
    geometry: RobotGeometry
    speed_bound_mps: float
    steering_bound_rad: float
    disturbance_m: float = 0.0
    disk_vertices: int = 8

    def __post_init__(self) -> None:
        if not self.wheelbase_m > 0:
            raise ValueError(f"BicycleMotion.wheelbase_m must be > 0, got {self.wheelbase_m}")
        if self.speed_bound_mps < 0 or self.steering_bound_rad < 0 or self.disturbance_m < 0:
            raise ValueError("BicycleMotion bounds e_v, e_delta, e_f must be >= 0")

    def inputs(self, control: tuple[float, ...] | None) -> tuple[Interval, Interval]:
        """The intervals of speed and steering angle allowed by the control and its bounds."""
        if control is None or len(control) != 2:
            raise ValueError(f"BicycleMotion needs control=(v_hat, delta_hat), got {control!r}")
        v_hat, delta_hat = float(control[0]), float(control[1])
        return (
            Interval.around(v_hat, self.speed_bound_mps),
            Interval.around(delta_hat, self.steering_bound_rad),
        )

    def propagate(self, markers, heading, dt_s, control=None):
        if dt_s == 0:
            return markers, heading
        speed, steer = self.inputs(control)
        travel = speed * dt_s  # v dt
        forward = travel * iv.cos(steer)  # v dt cos(delta)
        turn = travel * iv.sin(steer) / self.wheelbase_m  # omega
        half_turn = turn * 0.5
        sin_half_turn = iv.sin(half_turn)
        axle_dx = forward * heading.cos()
        axle_dy = forward * heading.sin()
        disturbance = None
        if self.disturbance_m > 0:
            disturbance = ConvexPolygon.disk((0.0, 0.0), self.disturbance_m, self.disk_vertices)
        moved = []
        for (mx, my), p in zip(self.geometry.marker_offsets_m, markers, strict=True):
            arm = math.hypot(mx, my)
            if arm == 0.0:
                dx, dy = axle_dx, axle_dy
            else:
                swing = heading.shift(Interval.point(math.atan2(my, mx)) + half_turn)
                chord = sin_half_turn * (-2.0 * arm)
                dx = axle_dx + chord * swing.sin()
                dy = axle_dy - chord * swing.cos()
            box = ConvexPolygon.box(dx.lo, dy.lo, dx.hi, dy.hi)
            q = p.minkowski(box)
            if disturbance is not None:
                q = q.minkowski(disturbance)
            moved.append(q)
        return tuple(moved), heading.shift(turn).widen(GUARD)

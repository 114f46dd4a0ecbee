"""An EKF for the valet comparison (Li et al. 2023, Sec. 6), set up as a tracking user would.

State (x, y, theta) of the rear-axle centre, the bicycle model of eq. (3) with the commanded
control; Q and R match the second moments of the true noise, uniform within its bounds
(variance bound^2 / 3): the control noise (e_v, e_delta) through the model's control Jacobian,
and per datum the detection noise plus the camera's pose uncertainty (its initial box and
heading arc, uniform). Latent correspondence (four identical markers): each detection is
associated with the marker nearest in Mahalanobis distance (global nearest neighbour), and
left out when even that one is beyond the 99.9 % chi-square gate (2 degrees of freedom). The
filter equations are FilterPy's (``hilloc.estimators.ekf.ExtendedKalmanFilter``). Its sets for
the scores: the 99 % confidence ellipsoid of the pose (chi-square r for n = 3); the body set is
the hull of the car's corners over poses on that ellipsoid (sampled), the heading arc its
projection on theta. Nothing here is a guarantee.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.stats import chi2

from hilloc.estimators import Detection, RobotGeometry
from hilloc.estimators.ekf import ExtendedKalmanFilter, confidence_radius
from hilloc.geometry import Arc, ConvexPolygon

UNIFORM_BOUND_TO_SIGMA = math.sqrt(3.0)
GATE = float(chi2.ppf(0.999, 2))


@dataclass(frozen=True)
class _Bicycle:
    """Eq. (3): x+ = x + v dt cos(theta) cos(delta), y+ likewise with sin(theta),
    theta+ = theta + v dt sin(delta) / L; B = (control Jacobian) diag(e_v, e_delta)."""

    wheelbase_m: float
    speed_bound_mps: float
    steering_bound_rad: float

    def linearize(self, x, dt_s, control):
        v, delta = control
        th = x[2]
        c, s, cd, sd = math.cos(th), math.sin(th), math.cos(delta), math.sin(delta)
        f = np.array([x[0] + v * dt_s * c * cd, x[1] + v * dt_s * s * cd, th + v * dt_s * sd / self.wheelbase_m])
        a = np.array([[1.0, 0.0, -v * dt_s * s * cd], [0.0, 1.0, v * dt_s * c * cd], [0.0, 0.0, 1.0]])
        g = np.array([[dt_s * c * cd, -v * dt_s * c * sd], [dt_s * s * cd, -v * dt_s * s * sd],
                      [dt_s * sd / self.wheelbase_m, v * dt_s * cd / self.wheelbase_m]])  # fmt: skip
        return f, a, g @ np.diag([self.speed_bound_mps, self.steering_bound_rad])

    def remainder(self, ellipsoid, dt_s, control):
        return None


@dataclass(frozen=True)
class _MarkerDatum:
    """Range ("range") or bearing ("bearing") of marker offset ``offset`` from camera ``camera``."""

    camera: tuple[float, float, float]
    offset: tuple[float, float]
    kind: str
    bound: float  # the root of the sum of the squared bounds of the independent uniform errors

    def linearize(self, x):
        c, s = math.cos(x[2]), math.sin(x[2])
        ox, oy = self.offset
        px, py = x[0] + c * ox - s * oy, x[1] + s * ox + c * oy
        dpx, dpy = -s * ox - c * oy, c * ox - s * oy  # d p / d theta
        dx, dy = px - self.camera[0], py - self.camera[1]
        r2 = dx * dx + dy * dy
        if self.kind == "range":
            r = math.sqrt(r2)
            return np.array([r]), np.array([[dx / r, dy / r, (dx * dpx + dy * dpy) / r]])
        h = math.remainder(math.atan2(dy, dx) - self.camera[2], 2 * math.pi)
        return np.array([h]), np.array([[-dy / r2, dx / r2, (dx * dpy - dy * dpx) / r2]])

    def noise(self):
        return np.array([[self.bound]])

    def residual(self, y, y_hat):
        d = float(np.atleast_1d(y)[0] - np.atleast_1d(y_hat)[0])
        return np.array([math.remainder(d, 2 * math.pi) if self.kind == "bearing" else d])


class ValetEKF:
    """``predict(dt_s, control)`` / ``update(detections_by_sensor)`` / ``body()`` / ``heading()``."""

    def __init__(
        self,
        vehicle: tuple[float, float, float],
        vehicle_half_width_m: float,
        heading_half_width_rad: float,
        cameras: Sequence[tuple[float, float, float]],
        camera_half_width_m: float,
        camera_heading_half_width_rad: float,
        geometry: RobotGeometry,
        wheelbase_m: float,
        speed_bound_mps: float,
        steering_bound_rad: float,
        bearing_bound_rad: float,
        range_bound_m: float | None,
    ) -> None:
        """``vehicle``: the centre of the initial sets (a box of half width
        ``vehicle_half_width_m`` around the pose, and the heading arc), each uniform."""
        process = _Bicycle(wheelbase_m, speed_bound_mps, steering_bound_rad)
        variance = np.array([vehicle_half_width_m**2, vehicle_half_width_m**2, heading_half_width_rad**2]) / 3
        self.filter = ExtendedKalmanFilter(process, np.array(vehicle, dtype=float), np.diag(variance),
                                           radius=confidence_radius(0.99, 3), bound_to_sigma=UNIFORM_BOUND_TO_SIGMA,
                                           measurement_bound_to_sigma=UNIFORM_BOUND_TO_SIGMA)  # fmt: skip
        self.cameras = [tuple(c) for c in cameras]
        self.u, self.u_phi = camera_half_width_m, camera_heading_half_width_rad
        self.geometry = geometry
        self.e_a, self.e_r = bearing_bound_rad, range_bound_m
        self.gated_out = 0

    def predict(self, dt_s: float, control: tuple[float, float]) -> None:
        self.filter.predict(dt_s, control)

    def _data(self, i: int, offset, det: Detection) -> list[tuple[float, _MarkerDatum]]:
        camera = self.cameras[i]
        distance = det.range_m if det.range_m is not None else 10.0
        # Camera position uniform in its box: each axis adds u^2 / 3 to a range's variance and
        # (u / r)^2 / 3 to a bearing's; its heading adds u_phi^2 / 3 to a bearing's.
        bearing = math.sqrt(self.e_a**2 + self.u_phi**2 + 2 * (self.u / distance) ** 2)
        data = [(det.bearing_rad, _MarkerDatum(camera, offset, "bearing", bearing))]
        if det.range_m is not None and self.e_r is not None:
            data.insert(0, (det.range_m, _MarkerDatum(camera, offset, "range", math.sqrt(self.e_r**2 + 2 * self.u**2))))
        return data

    def _distance(self, data) -> float:
        """The squared Mahalanobis distance of the joint innovation."""
        x, p = self.filter.mean, self.filter.covariance
        rows, residuals, noise = [], [], []
        for y, model in data:
            h, c = model.linearize(x)
            rows.append(c[0])
            residuals.append(float(model.residual(np.array([y]), h)[0]))
            noise.append((model.bound / UNIFORM_BOUND_TO_SIGMA) ** 2)
        c = np.array(rows)
        s = c @ p @ c.T + np.diag(noise)
        e = np.array(residuals)
        return float(e @ np.linalg.solve(s, e))

    def update(self, detections_by_sensor: Mapping[int, Sequence[Detection]]) -> None:
        for i, dets in detections_by_sensor.items():
            for det in dets:
                candidates = [self._data(i, offset, det) for offset in self.geometry.marker_offsets_m]
                distances = [self._distance(d) for d in candidates]
                best = int(np.argmin(distances))
                if distances[best] > GATE:
                    self.gated_out += 1
                    continue
                for y, model in candidates[best]:
                    self.filter.update(np.array([y]), model)

    def _poses(self, samples: int = 200) -> np.ndarray:
        """Poses on the 99 % ellipsoid's surface (a Fibonacci sphere) and its centre."""
        k = np.arange(samples) + 0.5
        z = 1 - 2 * k / samples
        phi = math.pi * (1 + math.sqrt(5.0)) * k
        sphere = np.column_stack((np.sqrt(1 - z * z) * np.cos(phi), np.sqrt(1 - z * z) * np.sin(phi), z))
        ellipsoid = self.filter.state
        return np.vstack((ellipsoid.center, ellipsoid.center + sphere @ ellipsoid.factor.T))

    def body(self) -> ConvexPolygon:
        poses = self._poses()
        corners = []
        for ox, oy in self.geometry.marker_offsets_m:
            c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
            corners.append(np.column_stack((poses[:, 0] + c * ox - s * oy, poses[:, 1] + s * ox + c * oy)))
        return ConvexPolygon.hull(np.vstack(corners))

    def heading(self) -> Arc:
        ellipsoid = self.filter.state
        return Arc.around(float(ellipsoid.center[2]), math.sqrt(float(ellipsoid.shape[2, 2])))

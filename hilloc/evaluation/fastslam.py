"""The FastSLAM baseline of Li et al. 2023, Sec. 6.1, for the valet comparison (not sound).

Each of the N particles holds a vehicle pose and a pose for every camera, sampled from the
same initial sets the set method starts from. A step samples the control noise (uniform
within e_v, e_delta) through the bicycle model of eq. (3); an update associates each
detection with the particle's nearest predicted marker (latent correspondence, per
particle), weights by a Gaussian likelihood whose variance matches the uniform noise
(bound^2 / 3; ``temper`` widens it; ``likelihood="uniform"``: the true noise's density with
soft edges), and resamples (systematic) when the effective sample size falls below N / 2,
then roughens (``roughening=0``: none, as in the first comparison).
The body estimate is the convex hull of every particle's markers, the heading estimate the
arc spanned by the particles' headings, as in the paper. Cameras are not refined per
particle (the paper's particles keep their sampled camera states too).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from hilloc.estimators import Detection, RobotGeometry
from hilloc.geometry import Arc, ConvexPolygon


class FastSLAM:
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
        particles: int = 100,
        seed: int = 0,
        likelihood: str = "gaussian",
        roughening: float = 0.2,
        temper: float = 2.0,
    ) -> None:
        if likelihood not in ("uniform", "gaussian"):
            raise ValueError(f"FastSLAM likelihood must be uniform or gaussian, got {likelihood!r}")
        if roughening < 0:
            raise ValueError(f"FastSLAM roughening must be >= 0, got {roughening}")
        if temper < 1:
            raise ValueError(f"FastSLAM temper must be >= 1 (a widened likelihood), got {temper}")
        self.likelihood = likelihood
        self.roughening = roughening
        self.temper = temper
        self.rng = np.random.default_rng(seed)
        n = particles
        u = self.rng.uniform
        self.pose = np.column_stack((
            vehicle[0] + u(-1, 1, n) * vehicle_half_width_m,
            vehicle[1] + u(-1, 1, n) * vehicle_half_width_m,
            vehicle[2] + u(-1, 1, n) * heading_half_width_rad,
        ))  # fmt: skip
        cams = np.asarray(cameras, dtype=float)
        self.cameras = cams[None, :, :] + np.stack((
            u(-1, 1, (n, len(cams))) * camera_half_width_m,
            u(-1, 1, (n, len(cams))) * camera_half_width_m,
            u(-1, 1, (n, len(cams))) * camera_heading_half_width_rad,
        ), axis=-1)  # fmt: skip
        self.offsets = np.asarray(geometry.marker_offsets_m, dtype=float)
        self.weights = np.full(n, 1.0 / n)
        self.wheelbase_m = wheelbase_m
        self.e_v, self.e_delta = speed_bound_mps, steering_bound_rad
        self.sigma_b = max(bearing_bound_rad, 1e-6) / math.sqrt(3)
        self.sigma_r = None if range_bound_m is None else max(range_bound_m, 1e-6) / math.sqrt(3)

    def markers(self) -> np.ndarray:
        """(particles, markers, 2) world positions."""
        x, y, th = self.pose[:, 0:1], self.pose[:, 1:2], self.pose[:, 2:3]
        c, s = np.cos(th), np.sin(th)
        mx, my = self.offsets[None, :, 0], self.offsets[None, :, 1]
        return np.stack((x + c * mx - s * my, y + s * mx + c * my), axis=-1)

    def predict(self, dt_s: float, control: tuple[float, float]) -> None:
        n = len(self.pose)
        v = control[0] + self.rng.uniform(-self.e_v, self.e_v, n)
        delta = control[1] + self.rng.uniform(-self.e_delta, self.e_delta, n)
        th = self.pose[:, 2]
        self.pose = np.column_stack((
            self.pose[:, 0] + v * dt_s * np.cos(th) * np.cos(delta),
            self.pose[:, 1] + v * dt_s * np.sin(th) * np.cos(delta),
            th + v * dt_s / self.wheelbase_m * np.sin(delta),
        ))  # fmt: skip

    def update(self, detections_by_sensor: Mapping[int, Sequence[Detection]]) -> None:
        markers = self.markers()  # (n, m, 2)
        log_w = np.log(self.weights + 1e-300)
        for i, dets in detections_by_sensor.items():
            cam = self.cameras[:, i, :]  # (n, 3)
            dx = markers[:, :, 0] - cam[:, None, 0]
            dy = markers[:, :, 1] - cam[:, None, 1]
            bearing = np.arctan2(dy, dx) - cam[:, None, 2]
            distance = np.hypot(dx, dy)
            for det in dets:
                eb = (det.bearing_rad - bearing + np.pi) % (2 * np.pi) - np.pi
                cost = self._cost(eb, self.sigma_b)
                if self.sigma_r is not None and det.range_m is not None:
                    cost = cost + self._cost(det.range_m - distance, self.sigma_r)
                log_w += -0.5 * cost.min(axis=1)  # nearest marker per particle
        log_w -= log_w.max()
        w = np.exp(log_w)
        self.weights = w / w.sum()
        if 1.0 / np.sum(self.weights**2) < len(self.weights) / 2:
            self._resample()

    def _cost(self, error: np.ndarray, sigma: float) -> np.ndarray:
        """-2 log likelihood. "gaussian": variance matched to the uniform noise (bound^2 / 3),
        tempered by widening sigma ``temper`` times (the likelihood to the power 1 / temper^2).
        "uniform": the true noise's density, flat within the bound (sigma sqrt(3)), with Gaussian
        shoulders of a tenth of the bound outside it so that a finite particle set is not wiped
        out by one datum (a tempered uniform)."""
        if self.likelihood == "gaussian":
            return (error / (sigma * self.temper)) ** 2
        bound = sigma * math.sqrt(3.0)
        return (np.maximum(np.abs(error) - bound, 0.0) / (0.1 * bound)) ** 2

    def _resample(self) -> None:
        """Systematic resampling, then roughening (Gordon, Salmond and Smith 1993): each pose
        component gets N(0, (K E N^(-1/d))^2) jitter, E its spread over the particles, d = 3."""
        n = len(self.weights)
        positions = (self.rng.random() + np.arange(n)) / n
        index = np.minimum(np.searchsorted(np.cumsum(self.weights), positions), n - 1)
        self.pose, self.cameras = self.pose[index], self.cameras[index]
        self.weights = np.full(n, 1.0 / n)
        if self.roughening > 0:
            spread = self.pose.max(axis=0) - self.pose.min(axis=0)
            self.pose = self.pose + self.rng.normal(0.0, 1.0, self.pose.shape) * (
                self.roughening * spread * n ** (-1 / 3)
            )

    def body(self) -> ConvexPolygon:
        return ConvexPolygon.hull(self.markers().reshape(-1, 2))

    def heading(self) -> Arc:
        th = self.pose[:, 2]
        mean = math.atan2(float(np.sin(th).mean()), float(np.cos(th).mean()))
        rel = (th - mean + np.pi) % (2 * np.pi) - np.pi
        return Arc.from_bounds(mean + float(rel.min()), mean + float(rel.max()))

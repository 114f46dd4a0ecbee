"""The automated-valet evaluation of Li et al. 2023, Sec. 6.1-6.2: set method vs FastSLAM.

21 stereo cameras (70 deg, 20 m) around a parking lot, a 4 m x 1.8 m car with four
identical corner markers (latent correspondence), dt = 0.5 s, the discrete bicycle model of
eq. (3), noise uniform within e_v = 0.1 m/s, e_delta = 0.5 deg, e_a = 1 deg, e_r = 0.1 m;
initial sets as in Sec. 6.2 (marker boxes of 1 m^2, camera boxes of 0.01 m^2, camera heading
intervals of 2 deg, all containing the truth). The car drives a loop (the paper used
MATLAB's valet toolbox for its path; a constant-steering loop stands in for it). Both
methods get the same measurements. Per step: containment of the true body and heading, and
the metrics m1 = V(P_xy & true body) / V(P_xy) and m2 = |max P_theta - true| +
|min P_theta - true|.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hilloc.evaluation.fastslam import FastSLAM
from hilloc.geometry import Arc, ConvexPolygon
from hilloc.simulation.vehicle import VehicleScenario, car_geometry, parking_lot_cameras
from hilloc.simulation.world import Pose2D


@dataclass(frozen=True)
class MethodStep:
    body_contained: bool
    heading_contained: bool
    m1: float
    m2_rad: float
    seconds: float


@dataclass(frozen=True)
class ValetStep:
    step: int
    set_method: MethodStep
    fastslam: MethodStep
    camera_areas_m2: tuple[float, ...] = ()
    camera_heading_widths_rad: tuple[float, ...] = ()
    ekf: MethodStep | None = None  # with estimators naming "ekf"


def _score(
    body: ConvexPolygon, heading: Arc, true_body: ConvexPolygon, true_heading: float, seconds: float
) -> MethodStep:
    corners = true_body.vertices
    body_in = bool(body.contains_points(corners, tol=1e-9).all())
    heading_in = true_heading in heading
    m1 = (body & true_body).area / body.area if body.area > 0 else 0.0
    # The arc's ends unwrapped next to the truth.
    offset = math.remainder(heading.start - true_heading, 2 * math.pi)
    lo = true_heading + offset
    hi = lo + heading.width
    m2 = abs(hi - true_heading) + abs(lo - true_heading)
    return MethodStep(body_in, heading_in, m1, m2, seconds)


def run_valet(
    steps: int = 60,
    seed: int = 0,
    particles: int = 100,
    loop_radius_m: float = 8.0,
    rrd_path: str | None = None,
    fastslam_options: dict | None = None,
    estimators: tuple[str, ...] = ("polytope", "fastslam"),
    **overrides: float,
) -> list[ValetStep]:
    """One seeded run. ``overrides`` change VehicleScenario's bounds and initial set sizes
    (bearing_bound_rad, range_bound_m, speed_bound_mps, steering_bound_rad,
    marker_half_width_m, sensor_half_width_m, sensor_heading_half_width_rad). With
    ``rrd_path``, the run is also recorded for Rerun: the set method's body set, FastSLAM's
    particle hull and particles, the true body and the cameras' sets, per step.
    ``fastslam_options``: FastSLAM's likelihood and roughening (default: the accepted baseline).
    ``estimators`` naming "ekf": the EKF of ``hilloc.evaluation.valet_ekf`` too, on the same
    measurements (the set method and FastSLAM always run)."""
    scenario = VehicleScenario(parking_lot_cameras(), car_geometry(), Pose2D(-8.0, -8.0, 0.0), seed=seed, **overrides)
    setm = scenario.localizer()
    fast = FastSLAM(**_shared_setup(scenario), particles=particles, seed=seed + 1000, **(fastslam_options or {}))
    ekf = None
    if "ekf" in estimators:
        from hilloc.evaluation.valet_ekf import ValetEKF

        ekf = ValetEKF(**_shared_setup(scenario))
    steer = math.atan(scenario.wheelbase_m / loop_radius_m)
    log = _Recorder(rrd_path) if rrd_path else None
    out = []
    for k in range(steps):
        control = scenario.step(2.0, steer)
        detections = scenario.detections()
        true_body = ConvexPolygon.hull(scenario.markers())
        t0 = time.perf_counter()
        setm.predict(scenario.dt_s, control)
        status = setm.update(detections)
        t1 = time.perf_counter()
        fast.predict(scenario.dt_s, control)
        fast.update(detections)
        t2 = time.perf_counter()
        ekf_step = None
        if ekf is not None:
            ekf.predict(scenario.dt_s, control)
            ekf.update(detections)
            spent = time.perf_counter() - t2
            ekf_step = _score(ekf.body(), ekf.heading(), true_body, scenario.pose.heading, spent)
        if not status.ok:
            raise RuntimeError(f"step {k}: the set method emptied {status.emptied}: {status.cause}")
        state = setm.state
        if log:
            log.step(k, state, fast, true_body)
        out.append(ValetStep(
            k,
            _score(state.body, state.heading, true_body, scenario.pose.heading, t1 - t0),
            _score(fast.body(), fast.heading(), true_body, scenario.pose.heading, t2 - t1),
            tuple(c.position.area for c in state.sensors),
            tuple(c.heading.width for c in state.sensors),
            ekf_step,
        ))  # fmt: skip
    if log:
        log.close()
    return out


def _shared_setup(scenario: VehicleScenario) -> dict:
    """What the probabilistic baselines start from and assume: the same sets and bounds."""
    return {
        "vehicle": (scenario.pose.x, scenario.pose.y, scenario.pose.heading),
        "vehicle_half_width_m": scenario.marker_half_width_m,
        "heading_half_width_rad": math.radians(5.0),
        "cameras": [(s.x, s.y, s.heading) for s in scenario.sensors],
        "camera_half_width_m": scenario.sensor_half_width_m,
        "camera_heading_half_width_rad": scenario.sensor_heading_half_width_rad,
        "geometry": scenario.geometry,
        "wheelbase_m": scenario.wheelbase_m,
        "speed_bound_mps": scenario.speed_bound_mps,
        "steering_bound_rad": scenario.steering_bound_rad,
        "bearing_bound_rad": scenario.bearing_bound_rad,
        "range_bound_m": scenario.range_bound_m,
    }


class _Recorder:
    """The valet run for Rerun (top-down 3-D, +Z up, as the live service's recordings)."""

    def __init__(self, path: str) -> None:
        import rerun as rr

        self.rr = rr
        self.rec = rr.RecordingStream("hilloc-valet", recording_id=Path(path).stem)
        self.rec.set_sinks(rr.FileSink(path))
        self.rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)

    @staticmethod
    def _loop(polygon: ConvexPolygon) -> np.ndarray:
        v = polygon.vertices
        closed = np.vstack((v, v[:1]))
        return np.column_stack((closed, np.zeros(len(closed))))

    def step(self, k: int, state, fast: FastSLAM, true_body: ConvexPolygon) -> None:
        rr, log = self.rr, self.rec.log
        self.rec.set_time("step", sequence=k)
        log("world/true_body", rr.LineStrips3D([self._loop(true_body)], colors=[[250, 250, 250]]))
        log("world/set_method/body", rr.LineStrips3D([self._loop(state.body)], colors=[[40, 140, 220]]))
        log("world/fastslam/hull", rr.LineStrips3D([self._loop(fast.body())], colors=[[60, 200, 90]]))
        particles = fast.markers().reshape(-1, 2)
        log("world/fastslam/particles", rr.Points3D(np.column_stack((particles, np.zeros(len(particles)))), radii=0.03))
        cameras = [self._loop(s.position) for s in state.sensors]
        log("world/cameras/position_sets", rr.LineStrips3D(cameras, colors=[[255, 160, 0]]))

    def close(self) -> None:
        self.rec.flush(timeout_sec=30.0)
        self.rec.disconnect()


def summarize(steps: list[ValetStep]) -> list[str]:
    lines = [f"{'method':<12} {'body in':>8} {'heading in':>10} {'mean m1':>8} {'mean m2 deg':>11} {'ms/step':>8}"]
    names = ("set_method", "fastslam") + (("ekf",) if steps and steps[0].ekf is not None else ())
    for name in names:
        rows = [getattr(s, name) for s in steps]
        body = np.mean([r.body_contained for r in rows])
        heading = np.mean([r.heading_contained for r in rows])
        m1, m2 = np.mean([r.m1 for r in rows]), math.degrees(np.mean([r.m2_rad for r in rows]))
        ms = 1000 * np.median([r.seconds for r in rows])
        lines.append(f"{name:<12} {body:>8.1%} {heading:>10.1%} {m1:>8.3f} {m2:>11.2f} {ms:>8.1f}")
    return lines

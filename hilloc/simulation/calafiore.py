"""Calafiore 2005, Sec. IV: a unicycle with five sonars in a four-walled room, the robust
ellipsoidal filter against the EKF, in Gaussian (simulation 1) and polarized uniform
(simulation 2) noise.

As the paper: the unicycle in chained form xi = (-theta, x1 c + x2 s, x2 c - x1 s) is linear,
xi+ = A_k xi + u_k + B_k w_k with T = 1 s (so L_a = 0); B_k = diag(0.014) nu_k / nu_max;
sonars at -pi/2, -pi/4, 0, pi/4, pi/2 from the heading with 80 deg beams; walls with normals
pi, pi/2, 0, -pi/2 at 2, 14, 25, 10 m; D = 0.05 m; 120 s, a measurement every 5 s; the
EKF gets Q = (B_k / 3.5)^2, R = (D / 3.5)^2 and its 99 % ellipsoid is r = 3.5.

What the paper leaves out, chosen here (also in docs/results.md):
- the sinusoidal nominal path: theta(t) = 0.5 sin(2 pi t / 60) rad from the origin, so
  omega = 0.5 (2 pi / 60) cos(2 pi t / 60); nu(t) = nu_max (0.75 + 0.25 cos(2 pi t / 60)),
  nu_max = 0.2 m/s. Inputs are applied in open loop; the truth differs by the noise only.
- the valid-reading rule (after Leonard and Durrant-Whyte's specular model, as [12]): a
  sonar returns the perpendicular distance d - n.p to the wall whose normal lies within half
  the beam (40 deg) of the sonar axis; at most one wall per sonar; echoes and crosstalk are
  neglected, as in the paper, and the filters are told which wall a reading comes from.
- each reading is its own update with |v| <= 1 (a slab); the process noise is ||w|| <= 1.
- the initial set: centre at the nominal start, P0 = diag(0.02 rad, 0.05 m, 0.05 m)^2;
  the EKF starts at the same centre with P0 / 3.5^2; the true start is drawn like the noise.
- simulation 1 draws w ~ N(0, I / 3.5^2) and v ~ N(0, 1 / 3.5^2), so the bounds can be
  exceeded (||w|| > 1 with probability 0.7 % per step); simulation 2 draws w uniformly in the
  part of the unit ball with w >= 0 and v uniformly in [0, 1] ("polarized in sign").
- the robust filter's L_c: bounded from the Hessian over the current ellipsoid (guaranteed;
  ``structured`` below, or Appendix C's norm bound), or 0 as the paper sets it.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from hilloc.estimators.ekf import ExtendedKalmanFilter
from hilloc.estimators.ellipsoidal import (
    EllipsoidalConfig,
    EllipsoidalFilter,
    Remainder,
    appendix_c_remainder,
)
from hilloc.estimators.ellipsoids import Ellipsoid

PERIOD_S = 1.0
HORIZON_STEPS = 120
UPDATE_EVERY = 5
V_MAX_MPS = 0.2
B_BOUND = 0.014
D_BOUND_M = 0.05
SONAR_ANGLES_RAD = (-math.pi / 2, -math.pi / 4, 0.0, math.pi / 4, math.pi / 2)
BEAM_RAD = math.radians(80.0)
WALLS = ((math.pi, 2.0), (math.pi / 2, 14.0), (0.0, 25.0), (-math.pi / 2, 10.0))  # (normal angle, distance m)
P0_DIAG = (0.02**2, 0.05**2, 0.05**2)
HEADING_AMPLITUDE_RAD = 0.5
PATH_PERIOD_S = 60.0


def nominal_inputs(k: int, v_max_mps: float = V_MAX_MPS) -> tuple[float, float]:
    """(nu_k m/s, omega_k rad/s) at step k of the sinusoidal nominal path."""
    phase = 2 * math.pi * k * PERIOD_S / PATH_PERIOD_S
    nu = v_max_mps * (0.75 + 0.25 * math.cos(phase))
    omega = HEADING_AMPLITUDE_RAD * (2 * math.pi / PATH_PERIOD_S) * math.cos(phase)
    return nu, omega


def to_chained(x: np.ndarray) -> np.ndarray:
    """(x1, x2, theta) -> xi."""
    c, s = math.cos(x[2]), math.sin(x[2])
    return np.array([-x[2], x[0] * c + x[1] * s, x[1] * c - x[0] * s])


def from_chained(xi: np.ndarray) -> np.ndarray:
    """xi -> (x1, x2, theta)."""
    c, s = math.cos(xi[0]), math.sin(xi[0])
    return np.array([xi[1] * c + xi[2] * s, -xi[1] * s + xi[2] * c, -xi[0]])


@dataclass(frozen=True)
class ChainedUnicycle:
    """The process model: xi+ = A_k xi + u_k + B_k w (exact under zero-order hold; affine),
    B_k = B nu_k / nu_max."""

    v_max_mps: float = V_MAX_MPS

    def linearize(self, x, dt_s, control):
        nu, omega = control
        a, u = _chained_step(nu, omega, dt_s)
        return a @ x + u, a, np.eye(3) * B_BOUND * nu / self.v_max_mps

    def remainder(self, ellipsoid, dt_s, control):
        return None


def _chained_step(nu: float, omega: float, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    wt = omega * dt_s
    c, s = math.cos(wt), math.sin(wt)
    a = np.array([[1.0, 0.0, 0.0], [0.0, c, s], [0.0, -s, c]])
    if abs(omega) < 1e-9:
        u = np.array([-wt, nu * dt_s, 0.0])
    else:
        u = np.array([-wt, s * nu / omega, (c - 1.0) * nu / omega])
    return a, u


@dataclass(frozen=True)
class SonarWallReading:
    """One sonar reading of wall (alpha, d): y = d - n . p(xi) + D v, |v| <= 1.

    ``remainder``: "structured" (default), "appendix-c", or "none". With g = n . p, the Hessian
    of n . p(xi) is [[-g, -b, a], [-b, 0, 0], [a, 0, 0]] (a^2 + b^2 = 1), so the second-order
    remainder is bounded by |dxi_1| (G |dxi_1| / 2 + ||dxi_23||) with G >= ||xi_23|| over the
    ellipsoid: L = G s_1 / 2 + s_23, W = e_1 (s_1, s_23 the ellipsoid's reach in xi_1, xi_23).
    Appendix C's bound uses m = ||Hessian|| <= (G + sqrt(G^2 + 4)) / 2 with W = I.
    """

    wall: int
    remainder_kind: str = "structured"

    def _normal(self) -> tuple[float, float, float]:
        alpha, d = WALLS[self.wall]
        return math.cos(alpha), math.sin(alpha), d

    def linearize(self, x):
        n1, n2, d = self._normal()
        c, s = math.cos(x[0]), math.sin(x[0])
        a = n1 * c - n2 * s
        b = n1 * s + n2 * c
        h = d - (a * x[1] + b * x[2])
        jac = -np.array([[-b * x[1] + a * x[2], a, b]])
        return np.array([h]), jac

    def noise(self):
        return np.array([[D_BOUND_M]])

    def residual(self, y, y_hat):
        return np.atleast_1d(y) - np.atleast_1d(y_hat)

    def remainder(self, ellipsoid: Ellipsoid) -> Remainder | None:
        if self.remainder_kind == "none":
            return None
        p = ellipsoid.shape
        s1 = math.sqrt(max(float(p[0, 0]), 0.0))
        s23 = math.sqrt(max(float(np.linalg.eigvalsh(p[1:, 1:])[-1]), 0.0))
        reach = (math.hypot(ellipsoid.center[1], ellipsoid.center[2]) + s23) * (1 + 1e-12)
        if self.remainder_kind == "appendix-c":
            m = (reach + math.sqrt(reach * reach + 4.0)) / 2.0 * (1 + 1e-12)
            return appendix_c_remainder(np.array([m]), ellipsoid)
        lvalue = (reach * s1 / 2.0 + s23) * (1 + 1e-12)
        return Remainder(np.array([[lvalue]]), np.array([[1.0, 0.0, 0.0]]))


@dataclass(frozen=True)
class SonarReadings:
    """All readings of one measurement time as one datum: y = h(xi) + D v with D = 0.05 I and
    ||v|| <= 1 on the vector of readings (the paper's "D = 0.05 I" read literally: one norm bound
    for the vector, as for w), instead of |v_i| <= 1 per reading.

    Remainder: each reading's is L_i p_i with |p_i| <= ||W (x - x_hat)|| (the same W for all,
    ``SonarWallReading.remainder``), so the stack is diag(L_i) p with ||p|| <= sqrt(m) ||W (x - x_hat)||.
    """

    walls: tuple[int, ...]
    remainder_kind: str = "structured"

    def _parts(self) -> list[SonarWallReading]:
        return [SonarWallReading(w, self.remainder_kind) for w in self.walls]

    def linearize(self, x):
        hs, cs = zip(*(part.linearize(x) for part in self._parts()), strict=True)
        return np.concatenate(hs), np.vstack(cs)

    def noise(self):
        return np.eye(len(self.walls)) * D_BOUND_M

    def residual(self, y, y_hat):
        return np.atleast_1d(y) - np.atleast_1d(y_hat)

    def remainder(self, ellipsoid: Ellipsoid) -> Remainder | None:
        parts = [part.remainder(ellipsoid) for part in self._parts()]
        if any(r is None for r in parts):
            return None
        lvalues = [float(r.L[0, 0]) for r in parts]
        return Remainder(np.diag(lvalues), math.sqrt(len(parts)) * parts[0].W * (1 + 1e-12))


def true_range(x: np.ndarray, wall: int) -> float:
    alpha, d = WALLS[wall]
    return d - (math.cos(alpha) * x[0] + math.sin(alpha) * x[1])


def valid_readings(x: np.ndarray) -> list[int]:
    """The walls seen by the sonars at pose x (one per sonar at most, see the module doc)."""
    walls = []
    for phi in SONAR_ANGLES_RAD:
        axis = x[2] + phi
        for i, (alpha, _d) in enumerate(WALLS):
            if abs(math.remainder(axis - alpha, 2 * math.pi)) <= BEAM_RAD / 2:
                walls.append(i)
                break
    return walls


# ----- one run ---------------------------------------------------------------------------
@dataclass(frozen=True)
class MethodResult:
    """Per-run figures of one method."""

    rms_m: float
    contained: float
    mean_trace: float
    mean_area_m2: float
    step_ms: float
    faults: int = 0
    guaranteed: bool = False
    inflated: int = 0
    unverified: int = 0


@dataclass(frozen=True)
class RunTrace:
    """What the run drew: truth and each method's ellipsoids, per step (for --rrd)."""

    truth: list[np.ndarray]
    nominal: list[np.ndarray]
    sets: dict[str, list[Ellipsoid]]


ROBUST_VARIANTS = {
    "robust": EllipsoidalConfig(),
    "robust_appendix_c": EllipsoidalConfig(),
    "robust_paper_lc0": EllipsoidalConfig(paper_mode=True),
}
_REMAINDER_OF = {"robust": "structured", "robust_appendix_c": "appendix-c", "robust_paper_lc0": "structured"}


def run_once(
    sim: int, seed: int, methods: tuple[str, ...] = ("robust", "ekf"), v_max_mps: float = V_MAX_MPS,
    p0_diag: tuple[float, float, float] = P0_DIAG, joint_readings: bool = False,
) -> tuple[dict[str, MethodResult], RunTrace]:
    """One 120-step run of simulation ``sim`` (1 or 2); every method sees the same data.
    ``v_max_mps``: the nominal path's top speed (how far it goes from the origin); ``p0_diag``:
    the initial set's diag(P0) (heading rad^2, positions m^2); ``joint_readings``: the readings
    of a measurement time are one datum with ||v|| <= 1 (``SonarReadings``; simulation 2 then
    draws v uniformly in the part of the unit ball with v >= 0), else one slab each, |v_i| <= 1.
    The EKF takes them one by one either way (the same for its diagonal R)."""
    if joint_readings and "ekf_matched" in methods:
        raise ValueError("run_once: ekf_matched tunes R to per-reading noise; not with joint_readings")
    if sim not in (1, 2):
        raise ValueError(f"sim must be 1 or 2, got {sim}")
    rng = np.random.default_rng(seed)
    p0 = np.diag(p0_diag)
    start = to_chained(np.zeros(3))
    e0 = np.linalg.cholesky(p0)
    xi = start + e0 @ _draw_ball(rng, 3, sim)
    process = ChainedUnicycle(v_max_mps)
    filters: dict[str, object] = {}
    for name in methods:
        if name == "ekf":
            filters[name] = ExtendedKalmanFilter(process, start, p0 / 3.5**2, radius=3.5)
        elif name == "ekf_matched":
            filters[name] = _matched_ekf(process, start, p0, sim)
        else:
            filters[name] = EllipsoidalFilter(process, Ellipsoid(start, p0), ROBUST_VARIANTS[name])
    truth, nominal = [], []
    nominal_xi = start.copy()
    sets: dict[str, list[Ellipsoid]] = {name: [] for name in methods}
    sq_err = dict.fromkeys(methods, 0.0)
    inside = dict.fromkeys(methods, 0)
    traces = dict.fromkeys(methods, 0.0)
    areas = dict.fromkeys(methods, 0.0)
    elapsed = dict.fromkeys(methods, 0.0)
    for k in range(HORIZON_STEPS):
        nu, omega = nominal_inputs(k, v_max_mps)
        a, u = _chained_step(nu, omega, PERIOD_S)
        bk = np.eye(3) * B_BOUND * nu / v_max_mps
        xi = a @ xi + u + bk @ _draw_ball(rng, 3, sim)
        nominal_xi = a @ nominal_xi + u
        x = from_chained(xi)
        readings = []
        if (k + 1) % UPDATE_EVERY == 0:
            walls = valid_readings(x)
            if joint_readings:
                noise = rng.normal(0.0, 1.0 / 3.5, len(walls)) if sim == 1 else _draw_ball(rng, len(walls), 2)
            else:
                noise = [_draw_scalar(rng, sim) for _ in walls]
            readings = [(w, true_range(x, w) + D_BOUND_M * float(v)) for w, v in zip(walls, noise, strict=True)]
        truth.append(xi.copy())
        nominal.append(nominal_xi.copy())
        for name, filt in filters.items():
            t0 = time.perf_counter()
            filt.predict(PERIOD_S, (nu, omega))
            if joint_readings and readings and not name.startswith("ekf"):
                walls = tuple(w for w, _ in readings)
                filt.update(np.array([y for _, y in readings]), SonarReadings(walls, _REMAINDER_OF.get(name, "none")))
            else:
                for wall, y in readings:
                    filt.update(np.array([y]), SonarWallReading(wall, _REMAINDER_OF.get(name, "none")))
            elapsed[name] += time.perf_counter() - t0
            est = filt.state if name.startswith("ekf") else filt.state.ellipsoid
            sets[name].append(est)
            pos = from_chained(est.center)
            sq_err[name] += (pos[0] - x[0]) ** 2 + (pos[1] - x[1]) ** 2
            inside[name] += est.contains(xi)
            traces[name] += est.trace
            areas[name] += est.volume_2d((1, 2))
    results = {}
    steps = HORIZON_STEPS
    for name, filt in filters.items():
        extra = {}
        if not name.startswith("ekf"):
            c = filt.counters
            extra = dict(
                faults=c.faults, guaranteed=filt.state.guaranteed, inflated=c.inflated, unverified=c.unverified
            )
        results[name] = MethodResult(
            rms_m=math.sqrt(sq_err[name] / steps),
            contained=inside[name] / steps,
            mean_trace=traces[name] / steps,
            mean_area_m2=areas[name] / steps,
            step_ms=1000 * elapsed[name] / steps,
            **extra,
        )
    return results, RunTrace(truth, nominal, sets)


def _matched_ekf(process: ChainedUnicycle, start: np.ndarray, p0: np.ndarray, sim: int) -> ExtendedKalmanFilter:
    """The EKF a Kalman-filter user would tune to the noise actually drawn: Q and R are its
    second moments (simulation 2: E[w w^T] = I / 5 in the unit ball, E[v^2] = 1 / 3 on [0, 1]),
    the 99 % ellipsoid from the chi-square inverse (r = 3.37). Simulation 1: the paper's EKF."""
    if sim == 1:
        return ExtendedKalmanFilter(process, start, p0 / 3.5**2, radius=3.5)
    return ExtendedKalmanFilter(process, start, p0 / 5.0, bound_to_sigma=math.sqrt(5.0),
                                measurement_bound_to_sigma=math.sqrt(3.0))  # fmt: skip


def _draw_ball(rng: np.random.Generator, dim: int, sim: int) -> np.ndarray:
    """Simulation 1: N(0, I / 3.5^2); simulation 2: uniform in the unit ball's part with w >= 0."""
    if sim == 1:
        return rng.normal(0.0, 1.0 / 3.5, dim)
    direction = np.abs(rng.normal(size=dim))
    direction /= np.linalg.norm(direction)
    return direction * rng.random() ** (1.0 / dim)


def _draw_scalar(rng: np.random.Generator, sim: int) -> float:
    return float(rng.normal(0.0, 1.0 / 3.5)) if sim == 1 else float(rng.random())


# ----- Monte Carlo ------------------------------------------------------------------------
@dataclass(frozen=True)
class Summary:
    """Mean and standard deviation over runs of each figure of each method."""

    sim: int
    runs: int
    mean: dict[str, MethodResult]
    std: dict[str, MethodResult]
    faults: dict[str, int]
    all_guaranteed: dict[str, bool]


def monte_carlo(sim: int, seed: int, runs: int, methods: tuple[str, ...], v_max_mps: float = V_MAX_MPS,
                p0_diag: tuple[float, float, float] = P0_DIAG,
                joint_readings: bool = False) -> tuple[Summary, RunTrace]:  # fmt: skip
    """``runs`` runs with seeds seed, seed+1, ...; the trace is the first run's."""
    per_method: dict[str, list[MethodResult]] = {m: [] for m in methods}
    first_trace = None
    for r in range(runs):
        results, trace = run_once(sim, seed + r, methods, v_max_mps, p0_diag, joint_readings)
        if first_trace is None:
            first_trace = trace
        for m, res in results.items():
            per_method[m].append(res)
    fields = ("rms_m", "contained", "mean_trace", "mean_area_m2", "step_ms")
    mean, std = {}, {}
    for m, rs in per_method.items():
        values = {f: np.array([getattr(r, f) for r in rs]) for f in fields}
        mean[m] = MethodResult(**{f: float(v.mean()) for f, v in values.items()})
        std[m] = MethodResult(**{f: float(v.std()) for f, v in values.items()})
    faults = {m: sum(r.faults for r in rs) for m, rs in per_method.items()}
    guaranteed = {m: all(r.guaranteed for r in rs) for m, rs in per_method.items()}
    return Summary(sim, runs, mean, std, faults, guaranteed), first_trace


def write_rrd(trace: RunTrace, path: str, sim: int) -> None:
    """The path, the truth and each method's position set over time (relative to the world)."""
    import rerun as rr
    import rerun.blueprint as rrb

    rec = rr.RecordingStream("hilloc-ellipsoid", recording_id=f"calafiore-sim{sim}")
    rec.set_sinks(rr.FileSink(path))
    rec.send_blueprint(
        rrb.Horizontal(
            rrb.Spatial2DView(name="room: truth and each method's position set", origin="world"),
            rrb.Vertical(
                rrb.TimeSeriesView(name="contains the truth (1) or not (0)", origin="metrics/contained"),
                rrb.TimeSeriesView(name="tr P", origin="metrics/trace"),
            ),
            column_shares=[2, 1],
        )
    )
    colors = {"robust": (40, 160, 255), "ekf": (255, 120, 40), "robust_paper_lc0": (120, 220, 120),
              "robust_appendix_c": (200, 80, 200), "ekf_matched": (255, 220, 60)}  # fmt: skip
    nominal_xy = [from_chained(n)[:2].tolist() for n in trace.nominal]
    truth_xy = [from_chained(t)[:2].tolist() for t in trace.truth]
    room = [[-2, -10], [25, -10], [25, 14], [-2, 14], [-2, -10]]
    rec.log("world/nominal_path", rr.LineStrips2D([nominal_xy], colors=[(150, 150, 150)]), static=True)
    rec.log("world/walls", rr.LineStrips2D([room], colors=[(200, 200, 200)]), static=True)
    for name in trace.sets:
        for kind in ("contained", "trace"):
            line = rr.SeriesLines(colors=[colors.get(name, (200, 200, 200))], names=[name])
            rec.log(f"metrics/{kind}/{name}", line, static=True)
    for k, xi in enumerate(trace.truth):
        rec.set_time("time", duration=(k + 1) * PERIOD_S)
        rec.log("world/truth", rr.Points2D([from_chained(xi)[:2]], radii=0.03, colors=[(255, 255, 255)]))
        rec.log("world/truth_path", rr.LineStrips2D([truth_xy[: k + 1]], colors=[(255, 255, 255)]))
        for name, sets in trace.sets.items():
            outline = position_outline(sets[k])
            rec.log(f"world/{name}/set", rr.LineStrips2D([outline], colors=[colors.get(name, (200, 200, 200))]))
            rec.log(f"world/{name}/centre", rr.Points2D([from_chained(sets[k].center)[:2]], radii=0.02))
            rec.log(f"metrics/contained/{name}", rr.Scalars(float(sets[k].contains(xi))))
            rec.log(f"metrics/trace/{name}", rr.Scalars(sets[k].trace))
    rec.flush()


def position_outline(ellipsoid: Ellipsoid, samples: int = 400) -> list[list[float]]:
    """For drawing: the convex hull of positions of points on the ellipsoid's surface."""
    from hilloc.geometry import ConvexPolygon

    rng = np.random.default_rng(0)
    z = rng.normal(size=(samples, 3))
    z /= np.linalg.norm(z, axis=1, keepdims=True)
    pts = ellipsoid.center + z @ ellipsoid.factor.T
    xy = [tuple(from_chained(p)[:2]) for p in pts]
    hull = ConvexPolygon.hull(xy).points
    return [list(p) for p in hull] + [list(hull[0])]

"""Step times of the ellipsoidal filter: closed form vs Clarabel vs cvxpy+Clarabel vs cvxpy+SCS, in one run.

    python benchmarks/bench_ellipsoid.py [--steps N]

The workload is Calafiore's Sec. IV model (n = 3) with the paper's L_c = 0, so that all three
paths solve the same problems: one predict (Theorem 1) and one scalar sonar update (Theorem 2)
per step, the three filters fed the same data and interleaved step by step so that the load on
the machine falls on all of them alike. The a-posteriori checks are included in the times.
Printed: median and p99 of predict+update, of predict and of update alone, and the ratio of
each median to the closed form's. A second table times the guaranteed filter (L_c bounded,
SDP update) with Clarabel. The issue's targets: <= 0.2 ms closed form, <= 2 ms SDP.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from hilloc.estimators.ellipsoidal import EllipsoidalConfig, EllipsoidalFilter, FilterCounters
from hilloc.estimators.ellipsoids import Ellipsoid
from hilloc.simulation import calafiore as cal

CONFIGS = {
    "closed form": EllipsoidalConfig(paper_mode=True),
    "Clarabel (conic form built here)": EllipsoidalConfig(paper_mode=True, method="sdp", fallback_solver=""),
    "cvxpy+Clarabel": EllipsoidalConfig(paper_mode=True, method="sdp", solver="CVXPY-CLARABEL", fallback_solver=""),
    "cvxpy+SCS": EllipsoidalConfig(paper_mode=True, method="sdp", solver="CVXPY-SCS", fallback_solver=""),
    "guaranteed (L_c bounded), Clarabel": EllipsoidalConfig(),
}


def run(steps: int) -> tuple[dict[str, dict[str, np.ndarray]], dict[str, FilterCounters]]:
    rng = np.random.default_rng(0)
    start = cal.to_chained(np.zeros(3))
    p0 = np.diag(cal.P0_DIAG)
    filters = {
        name: EllipsoidalFilter(cal.ChainedUnicycle(), Ellipsoid(start, p0), cfg) for name, cfg in CONFIGS.items()
    }
    times = {name: {"predict": [], "update": [], "step": []} for name in CONFIGS}
    xi = start + np.linalg.cholesky(p0) @ (rng.uniform(-0.5, 0.5, 3))
    for k in range(steps):
        nu, omega = cal.nominal_inputs(k % cal.HORIZON_STEPS)
        a, u = cal._chained_step(nu, omega, cal.PERIOD_S)
        xi = a @ xi + u + np.eye(3) * cal.B_BOUND * nu / cal.V_MAX_MPS @ rng.uniform(-0.5, 0.5, 3)
        x = cal.from_chained(xi)
        wall = cal.valid_readings(x)[k % len(cal.valid_readings(x))]
        y = np.array([cal.true_range(x, wall) + cal.D_BOUND_M * rng.uniform(-1, 1)])
        reading = cal.SonarWallReading(wall)
        for name, filt in filters.items():
            t0 = time.perf_counter()
            filt.predict(cal.PERIOD_S, (nu, omega))
            t1 = time.perf_counter()
            status = filt.update(y, reading)
            t2 = time.perf_counter()
            assert status.verified, (name, k, status)
            times[name]["predict"].append(t1 - t0)
            times[name]["update"].append(t2 - t1)
            times[name]["step"].append(t2 - t0)
            if k % cal.HORIZON_STEPS == cal.HORIZON_STEPS - 1:  # a fresh 120-s run, the sets stay realistic
                filt.reinitialize(Ellipsoid(xi, p0))
    ms = {name: {part: np.array(v[5:]) * 1e3 for part, v in parts.items()} for name, parts in times.items()}
    return ms, {name: filt.counters for name, filt in filters.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=400)
    args = parser.parse_args()
    times, counters = run(args.steps)
    base = {part: float(np.median(times["closed form"][part])) for part in ("step", "predict", "update")}
    print(f"{args.steps} steps (n = 3, one predict + one scalar update each); times in ms")
    print(f"{'path':38s} {'step median':>12s} {'p99':>8s} {'ratio':>8s} {'predict':>9s} {'update':>9s}")
    for name, parts in times.items():
        med = float(np.median(parts["step"]))
        p99 = float(np.percentile(parts["step"], 99))
        pm, um = float(np.median(parts["predict"])), float(np.median(parts["update"]))
        print(f"{name:38s} {med:12.3f} {p99:8.3f} {med / base['step']:8.1f} {pm:9.3f} {um:9.3f}")
    for name, c in counters.items():
        print(f"{name}: {c.solves} SDP solves, {c.inflated} inflated, {c.non_optimal} non-optimal, "
              f"{c.unverified} unverified, {c.faults} faults")  # fmt: skip


if __name__ == "__main__":
    main()

"""Kieffer et al. 2000 with hilloc's batch masked SIVIA, and hilloc's paver against codac's (run by hand).

    pip install -e '.[bench]'        # codac 2.1, for the side-by-side part (skipped when absent)
    python benchmarks/bench_sivia.py [--repeats N] [--q-max Q] [--quick]

Prints, in one run:
- case 1 (Table 4): time of each combination of tests, with and without masks;
- case 2: time and connected components;
- case 3 (Table 5): per q, boxes, volume, bounding box, time and cumulated time;
- the lab tracker: the q-relaxed polygon update against the plain one (time, area, containment,
  with and without a lidar fooled by a chair leg) and the global restart's time and area;
- the landmark problem (pose in [-12, 12]^2 x [0, 2 pi] from 6 landmarks seen in the robot frame
  to +-0.05 m, eps = 0.04, q = 0, and q = 2 with 2 gross outliers): hilloc's paver (test +
  forward-backward contractor) and codac's ``pave`` with ``SepInverse`` separators (``&`` / ``SepQInter``),
  boxes, truth inside, median and p99 time, and the time ratio hilloc / codac.
Times are wall-clock medians over ``--repeats`` runs in this process (the machine is shared: see
the process-CPU column too).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from hilloc.intervals.cases import EPS, HEADING_PERIOD, case
from hilloc.intervals.landmarks import DOMAIN_HI, DOMAIN_LO, landmark_problem
from hilloc.intervals.paver import pave


def timed(fn, repeats: int):
    walls, cpus, result = [], [], None
    for _ in range(repeats):
        w0, c0 = time.perf_counter(), time.process_time()
        result = fn()
        walls.append(time.perf_counter() - w0)
        cpus.append(time.process_time() - c0)
    return result, float(np.median(walls)), float(np.percentile(walls, 99)), float(np.median(cpus))


def table_4(repeats: int) -> None:
    problem = case(1)
    print("Case 1 (Table 4): truth (-2, 3, 9 pi/32), eps 0.04")
    print(f"{'tests':<8} {'mask':<5} {'median s':>9} {'p99 s':>7} {'cpu s':>7} {'boxes':>6} {'tested':>7} truth in")
    combos = (("t_dat", False, False), ("t_room", True, False), ("t_leg", False, True), ("t_ideal", True, True))
    for name, in_room, leg_in in combos:
        for masked in (False, True):
            paving, med, p99, cpu = timed(lambda: problem.solve(0, EPS, masked, in_room, leg_in), repeats)  # noqa: B023
            print(f"{name:<8} {'yes' if masked else 'no':<5} {med:>9.3f} {p99:>7.3f} {cpu:>7.3f} "
                  f"{len(paving.outer_lo):>6} {paving.tested_boxes:>7} {paving.contains(problem.truth)}")  # fmt: skip


def case_2(repeats: int) -> None:
    problem = case(2)
    paving, med, p99, cpu = timed(lambda: problem.solve(), repeats)
    print(f"\nCase 2: truth (1, -7.5, pi): {len(paving.outer_lo)} boxes, "
          f"{paving.components(HEADING_PERIOD)} connected components, truth in {paving.contains(problem.truth)}, "
          f"median {med:.3f} s (p99 {p99:.3f}, cpu {cpu:.3f})")  # fmt: skip


def table_5(q_max: int) -> None:
    problem = case(3)
    print(f"\nCase 3 (Table 5): {problem.outliers} outliers injected, no in_room; cumulated time over q")
    print(f"{'q':>3} {'boxes':>6} {'volume':>10} {'time s':>7} {'cum. s':>7} truth in  bounding box")
    total = 0.0
    for q in range(q_max + 1):
        paving, wall, _, _ = timed(lambda: problem.solve(q), 1)  # noqa: B023
        total += wall
        hull = paving.hull()
        box = "empty" if hull is None else "".join(
            f"[{lo:.2f}, {hi:.2f}]" for lo, hi in zip(np.floor(hull[0] * 100) / 100, np.ceil(hull[1] * 100) / 100,
                                                      strict=True))  # fmt: skip
        print(f"{q:>3} {len(paving.outer_lo):>6} {paving.volume_outer:>10.3e} {wall:>7.2f} {total:>7.2f} "
              f"{str(paving.contains(problem.truth)):<9} {box}")  # fmt: skip


def codac_landmarks(problem, q: int):
    import codac as cd

    x = cd.VectorVar(3)
    seps = []
    for (lx, ly), ul, uh, vl, vh in zip(problem.landmarks, problem.u_lo, problem.u_hi, problem.v_lo, problem.v_hi,
                                        strict=True):  # fmt: skip
        f = cd.AnalyticFunction([x], cd.vec(cd.cos(x[2]) * (lx - x[0]) + cd.sin(x[2]) * (ly - x[1]),
                                            -cd.sin(x[2]) * (lx - x[0]) + cd.cos(x[2]) * (ly - x[1])))  # fmt: skip
        seps.append(cd.SepInverse(f, cd.IntervalVector([[ul, uh], [vl, vh]])))
    if q == 0:
        sep = seps[0]
        for s in seps[1:]:
            sep = sep & s
    else:
        sep = cd.SepQInter(q, seps)
    domain = cd.IntervalVector([[DOMAIN_LO[i], DOMAIN_HI[i]] for i in range(3)])
    return lambda: cd.pave(domain, sep, EPS)


def codac_summary(paving, truth) -> tuple[int, int, bool]:
    import codac as cd

    outer = paving.boxes(cd.PavingInOut.outer)
    inner = paving.boxes(cd.PavingInOut.inner)
    inside = any(all(b[i].lb() <= truth[i] <= b[i].ub() for i in range(3)) for b in outer)
    return len(outer), len(inner), inside


def landmarks(repeats: int) -> None:
    print("\nLandmark problem: 6 landmarks to +-0.05 m, [-12, 12]^2 x [0, 2 pi], eps 0.04")
    print(f"{'q':>2} {'outliers':>8} {'method':<22} {'boxes':>6} {'inner':>6} {'truth in':>8} {'median ms':>10} "
          f"{'p99 ms':>7} {'ratio':>6}")  # fmt: skip
    try:
        import codac  # noqa: F401

        have_codac = True
    except ImportError:
        have_codac = False
    for q in (0, 2):
        problem = landmark_problem(outliers=q)
        test, ctc = problem.test(q), problem.contractor(q)
        rows = []
        paving, med, p99, _ = timed(lambda: pave(DOMAIN_LO, DOMAIN_HI, test, EPS, contractor=ctc), repeats)  # noqa: B023
        rows.append(("hilloc test+contractor", len(paving.outer_lo), len(paving.inner_lo),
                     paving.contains(problem.truth), med, p99))  # fmt: skip
        paving, med2, p992, _ = timed(lambda: pave(DOMAIN_LO, DOMAIN_HI, test, EPS), repeats)  # noqa: B023
        rows.append(("hilloc test only", len(paving.outer_lo), len(paving.inner_lo), paving.contains(problem.truth),
                     med2, p992))  # fmt: skip
        base = None
        if have_codac:
            run = codac_landmarks(problem, q)
            cp, cmed, cp99, _ = timed(run, repeats)
            n_out, n_in, inside = codac_summary(cp, problem.truth)
            rows.append(("codac pave + SepInverse", n_out, n_in, inside, cmed, cp99))
            base = cmed
        for name, n_out, n_in, inside, m, p in rows:
            ratio = f"{m / base:>6.2f}" if base else "   n/a"
            print(f"{q:>2} {problem.outliers:>8} {name:<22} {n_out:>6} {n_in:>6} {str(inside):>8} {1e3 * m:>10.1f} "
                  f"{1e3 * p:>7.1f} {ratio}")  # fmt: skip
    if not have_codac:
        print("(codac not installed: pip install -e '.[bench]' for the side-by-side rows)")


def lab_tracker(samples: int) -> None:
    """The q-relaxed polygon update against the plain one, and the global restart, on the lab's 3 lidars."""
    from hilloc.estimators.global_init import global_marker_set
    from hilloc.estimators.qrelaxed import qrelaxed_intersection, sensor_constraint
    from hilloc.estimators.types import SensorModel
    from hilloc.geometry import ConvexPolygon
    from hilloc.simulation import lab
    from hilloc.simulation.world import detect

    rng = np.random.default_rng(0)
    sensors = lab.sensor_states()
    model = SensorModel(lab.BEARING_BOUND_RAD, lab.RANGE_BOUND_M)
    rows = {name: {"t": [], "area": [], "in": []} for name in ("plain", "q=1", "plain, fooled", "q=1, fooled")}
    restart = {"t": [], "area": [], "in": []}
    x0, y0, x1, y1 = lab.DRIVE_REGION
    for _ in range(samples):
        marker = (rng.uniform(x0, x1), rng.uniform(y0, y1))
        prior = ConvexPolygon.box(marker[0] - 0.2, marker[1] - 0.15, marker[0] + 0.25, marker[1] + 0.2)
        dets = [detect(p, marker, lab.BEARING_BOUND_RAD, lab.RANGE_BOUND_M, rng) for p in lab.LIDAR_POSES]
        fooled = list(dets)
        leg = (marker[0] + rng.uniform(0.4, 1.0), marker[1] - rng.uniform(0.4, 1.0))
        fooled[2] = detect(lab.LIDAR_POSES[2], leg, 0.0, 0.0, rng)  # lidar 3 sees a leg, the bar is occluded
        for suffix, data in (("", dets), (", fooled", fooled)):
            constraints = [sensor_constraint(s, model, [d]) for s, d in zip(sensors, data, strict=True)]
            for name, q in (("plain", 0), ("q=1", 1)):
                t0 = time.perf_counter()
                out = qrelaxed_intersection(prior, constraints, q)
                rows[name + suffix]["t"].append(time.perf_counter() - t0)
                rows[name + suffix]["area"].append(out.area)
                rows[name + suffix]["in"].append(out.contains(marker))
        t0 = time.perf_counter()
        hull = global_marker_set(sensors, [model] * 3, {i: [d] for i, d in enumerate(fooled)}, lab.field(), q=1)
        restart["t"].append(time.perf_counter() - t0)
        restart["area"].append(hull.area)
        restart["in"].append(hull.contains(marker))
    print(f"\nLab tracker, {samples} random marker positions, 3 lidars (lab bounds), prior 0.45 m x 0.35 m box")
    print(f"{'update':<16} {'median ms':>10} {'p99 ms':>7} {'median area m^2':>16} {'truth in':>9}")
    for name, r in rows.items():
        print(f"{name:<16} {1e3 * np.median(r['t']):>10.3f} {1e3 * np.percentile(r['t'], 99):>7.3f} "
              f"{np.median(r['area']):>16.5f} {np.mean(r['in']):>9.1%}")  # fmt: skip
    ratio = np.median(np.array(rows["q=1"]["area"]) / np.maximum(np.array(rows["plain"]["area"]), 1e-12))
    print(f"tightness: median area(q=1) / area(plain) = {ratio:.2f} (no outlier)")
    print(f"global restart (q=1, one lidar fooled, whole field, eps 0.02 m): median {1e3 * np.median(restart['t']):.1f}"
          f" ms, p99 {1e3 * np.percentile(restart['t'], 99):.1f} ms, median area {np.median(restart['area']):.4f} m^2 "
          f"(field {lab.field().area:.1f} m^2), truth in {np.mean(restart['in']):.1%}")  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--q-max", type=int, default=6, help="case 3: last q (default 6; the paper went to 10)")
    parser.add_argument("--quick", action="store_true", help="landmarks only")
    args = parser.parse_args()
    if not args.quick:
        table_4(max(1, args.repeats // 2))
        case_2(args.repeats)
        table_5(args.q_max)
    landmarks(max(args.repeats, 20))
    lab_tracker(100)


if __name__ == "__main__":
    main()

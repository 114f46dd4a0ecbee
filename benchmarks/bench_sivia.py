"""Kieffer et al. 2000 with hilloc's batch masked SIVIA, against an older revision and codac (run by hand).

    pip install -e '.[bench]'        # codac 2.1, for the side-by-side part (skipped when absent)
    python benchmarks/bench_sivia.py [--repeats N] [--q-max Q] [--baseline REV] [--quick]

Prints, in one run:
- the speed targets against revision REV (default ad65fd6, before this session's speed work),
  both imported into this process (REV's ``hilloc`` from ``git archive``, renamed), runs
  interleaved: case 1 (t_ideal, masks) and case 3 cumulated over q = 0..Q (REV: one search per
  q; this tree: OMNE's chain from the previous q's leaves), median, p99 and ratio;
- case 1 (Table 4): time of each combination of tests, with and without masks;
- case 2: time and connected components;
- case 3 (Table 5): per q, boxes, volume, bounding box, time and cumulated time;
- the landmark problem (pose in [-12, 12]^2 x [0, 2 pi] from 6 landmarks seen in the robot frame
  to +-0.05 m, eps = 0.04, q = 0, and q = 2 with 2 gross outliers): hilloc's paver (test +
  forward-backward contractor) and codac's ``pave`` with ``SepInverse`` separators (``&`` / ``SepQInter``),
  boxes, truth inside, median and p99 time, and the time ratio hilloc / codac;
- the lab tracker on simulated scans with one lidar fooled (``hilloc.simulation.fooled``): the
  plain update against the q-relaxed one over the last 3 lidar updates and over each lidar's
  latest update (q = 1), time per fold,
  set area, containment, empty sets; and one-step figures of the q-relaxed polygon update and of
  the global restart.
Times are wall-clock over ``--repeats`` runs in this process, after one warm-up run (numba's
compiled kernels load then), with the process's CPU time beside them where the machine's load
matters; with 5 repeats a p99 is about the slowest run.
"""

from __future__ import annotations

import argparse
import importlib
import io
import re
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

import numpy as np

from hilloc.intervals.cases import EPS, HEADING_PERIOD, case, omne
from hilloc.intervals.landmarks import DOMAIN_HI, DOMAIN_LO, landmark_problem
from hilloc.intervals.paver import pave


def timed(fn, repeats: int):
    walls, cpus, result = [], [], fn()  # the warm-up run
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


ROOT = Path(__file__).resolve().parents[1]
BASELINE_PACKAGE = "hilloc_baseline"


def import_baseline(rev: str):
    """Revision ``rev``'s ``hilloc.intervals.cases``, imported as ``hilloc_baseline`` (None without git)."""
    try:
        archive = subprocess.run(["git", "archive", rev, "hilloc"], cwd=ROOT, capture_output=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError) as e:
        print(f"(no baseline: git archive {rev} failed: {e})")
        return None
    tmp = Path(tempfile.mkdtemp(prefix="hilloc-baseline-"))
    with tarfile.open(fileobj=io.BytesIO(archive)) as tar:
        tar.extractall(tmp, filter="data")
    (tmp / "hilloc").rename(tmp / BASELINE_PACKAGE)
    for path in (tmp / BASELINE_PACKAGE).rglob("*.py"):
        path.write_text(re.sub(r"\b(from|import) hilloc\b", rf"\1 {BASELINE_PACKAGE}", path.read_text()))
    sys.path.insert(0, str(tmp))
    return importlib.import_module(f"{BASELINE_PACKAGE}.intervals.cases")


def _stats(times: list[float]) -> tuple[float, float]:
    return float(np.median(times)), float(np.percentile(times, 99))


def against_baseline(rev: str, repeats: int, q_max: int) -> None:
    """The issue's speed targets: case 1 <= 0.2 s, case 3 cumulated to q = 6 <= 5 s."""
    old = import_baseline(rev)
    if old is None:
        return
    new_1, old_1 = case(1), old.case(1)
    new_3, old_3 = case(3), old.case(3)

    def new_case_3():
        return [paving for _, paving in omne(new_3, EPS, q_max)]

    def old_case_3():
        return [old_3.solve(q) for q in range(q_max + 1)]

    rows = (("case 1, t_ideal, masks", new_1.solve, old_1.solve, 0.2),
            (f"case 3, q = 0..{q_max} cumulated", new_case_3, old_case_3, 5.0))  # fmt: skip
    print(f"Against {rev} (same process, runs interleaved, {repeats} each after a warm-up)")
    print(f"{'problem':<28} {'rev median s':>12} {'rev p99 s':>9} {'rev cpu s':>9} {'this median s':>13} "
          f"{'this p99 s':>10} {'this cpu s':>10} {'ratio':>6} {'cpu ratio':>9} {'target s':>8}  same")  # fmt: skip
    for name, new_fn, old_fn, target in rows:
        new_out, old_out = new_fn(), old_fn()  # warm-up (compiles or loads the kernels)
        new_t, old_t, new_c, old_c = [], [], [], []
        for _ in range(repeats):
            for fn, sink, cpu in ((old_fn, old_t, old_c), (new_fn, new_t, new_c)):
                t0, c0 = time.perf_counter(), time.process_time()
                fn()
                sink.append(time.perf_counter() - t0)
                cpu.append(time.process_time() - c0)
        new_p, old_p = (x if isinstance(x, list) else [x] for x in (new_out, old_out))
        same = len(new_p) == len(old_p) and all(
            np.array_equal(np.sort(a.outer_lo, axis=0), np.sort(b.outer_lo, axis=0))
            and np.array_equal(np.sort(a.outer_hi, axis=0), np.sort(b.outer_hi, axis=0))
            for a, b in zip(new_p, old_p, strict=True))  # fmt: skip
        (om, op), (nm, np99) = _stats(old_t), _stats(new_t)
        oc, nc = float(np.median(old_c)), float(np.median(new_c))
        print(f"{name:<28} {om:>12.3f} {op:>9.3f} {oc:>9.3f} {nm:>13.3f} {np99:>10.3f} {nc:>10.3f} {nm / om:>6.2f} "
              f"{nc / oc:>9.2f} {target:>8.1f}  {same}")  # fmt: skip
    print("(median CPU time of this process: the machine is shared, and wall time doubles while another job runs)")


def table_5(q_max: int) -> None:
    problem = case(3)
    print(f"\nCase 3 (Table 5): {problem.outliers} outliers injected, no in_room; OMNE's chain (each q from the "
          f"previous q's leaves), cumulated time over q")  # fmt: skip
    print(f"{'q':>3} {'boxes':>6} {'tested':>7} {'volume':>10} {'time s':>7} {'cum. s':>7} truth in  bounding box")
    total = 0.0
    start = time.perf_counter()
    for q, paving in omne(problem, EPS, q_max, stop_when_nonempty=False):
        wall = time.perf_counter() - start
        total += wall
        hull = paving.hull()
        box = "empty" if hull is None else "".join(
            f"[{lo:.2f}, {hi:.2f}]" for lo, hi in zip(np.floor(hull[0] * 100) / 100, np.ceil(hull[1] * 100) / 100,
                                                      strict=True))  # fmt: skip
        print(f"{q:>3} {len(paving.outer_lo):>6} {paving.tested_boxes:>7} {paving.volume_outer:>10.3e} {wall:>7.2f} "
              f"{total:>7.2f} {str(paving.contains(problem.truth)):<9} {box}")  # fmt: skip
        start = time.perf_counter()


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
    """One step: the q-relaxed polygon update against the plain one, and the global restart, on the lab's 3 lidars."""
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


def lab_fooled(seeds: int, revolutions: int = 40) -> None:
    """The lab pipeline on simulated scans, plain update against the q-relaxed windows (the last 3
    updates, and each lidar's latest; q = 1)."""
    from dataclasses import replace

    from hilloc.config import QRelaxedUpdate, load_calibration, load_hardware
    from hilloc.live.pipeline import LabPipeline
    from hilloc.simulation.fooled import fooled_lidar_scans
    from hilloc.simulation.scene import Scene

    hardware = load_hardware(ROOT / "hardware/lab.toml")
    base = load_calibration(ROOT / "calibration/lab.toml", hardware)
    bounds = tuple(replace(c, bearing_bound_rad=np.radians(4.0), range_bound_m=0.05) for c in base.lidars)
    base = replace(base, lidars=bounds)
    updates = (("plain", base), ("q-relaxed k=3 q=1", replace(base, qrelaxed_update=QRelaxedUpdate(3, 1))),
               ("q-relaxed each q=1", replace(base, qrelaxed_update=QRelaxedUpdate(None, 1))))  # fmt: skip
    scenarios = (("no one fooled", None), ("leg 0.39 m off", (0.3, -0.25)), ("leg 0.11 m off", (0.1, -0.05)))
    print(f"\nLab pipeline, simulated scans of 3 lidars, {revolutions} revolutions x {seeds} seeds; lidar 3 fooled "
          f"(bar hidden, a chair leg seen) in revolutions 12-29; e_a 4 deg, e_r 0.05 m")  # fmt: skip
    print(f"{'scenario':<15} {'update':<18} {'folds':>5} {'median ms':>9} {'p99 ms':>7} {'median m^2':>10} "
          f"{'p90 m^2':>8} {'truth in':>8} {'emptied':>7}")  # fmt: skip
    for scenario, leg in scenarios:
        for name, calibration in updates:
            times, areas, inside, emptied = [], [], [], 0
            for seed in range(seeds):
                scene = Scene()
                pipeline = LabPipeline(hardware, calibration)
                for scan, _ in fooled_lidar_scans(revolutions, np.random.default_rng(seed), scene, leg):
                    t0 = time.perf_counter()
                    result = pipeline.process(scan)
                    dt = time.perf_counter() - t0
                    if result is None:
                        continue
                    times.append(dt)
                    marker = result.state.markers[0]
                    areas.append(marker.area)
                    inside.append(marker.contains(scene.bar_centre(result.time_s)))
                emptied += pipeline.reinitializations
            print(f"{scenario:<15} {name:<18} {len(times):>5} {1e3 * np.median(times):>9.2f} "
                  f"{1e3 * np.percentile(times, 99):>7.2f} {np.median(areas):>10.4f} {np.percentile(areas, 90):>8.4f} "
                  f"{np.mean(inside):>8.1%} {emptied:>7}")  # fmt: skip
    print("(time per fold: LabPipeline.process, bar detection included; a plain update that empties the set "
          "restarts from the global set, q = 1, and counts in 'emptied')")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--q-max", type=int, default=6, help="case 3: last q (default 6; the paper went to 10)")
    parser.add_argument("--baseline", default="ad65fd6", help="revision to time against (git archive)")
    parser.add_argument("--quick", action="store_true", help="landmarks only")
    args = parser.parse_args()
    if not args.quick:
        against_baseline(args.baseline, args.repeats, args.q_max)
        table_4(max(1, args.repeats // 2))
        case_2(args.repeats)
        table_5(args.q_max)
    landmarks(max(args.repeats, 20))
    lab_fooled(3)
    lab_tracker(100)


if __name__ == "__main__":
    main()

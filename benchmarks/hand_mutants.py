"""Hand-written mutants of the soundness margins that mutmut does not generate.

mutmut mutates expressions inside functions; it does not delete a statement such as a
``predict`` call, and it does not touch module constants (the guards and tolerances). Each
mutant below is applied to a copy of the tree in a temporary directory, the named tests are
run there (``-x``), and the mutant counts as killed when they fail. Run from the repository
root::

    python benchmarks/hand_mutants.py            # all of them
    python benchmarks/hand_mutants.py clip_tol   # the ones whose name contains "clip_tol"

Prints one line per mutant and exits non-zero if a mutant that is not listed as justified in
docs/mutation.md survives.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
GEOMETRY_TESTS = ("tests/test_mutants.py", "tests/test_interval.py", "tests/test_arc.py", "tests/test_polygon.py",
                  "tests/test_kernels.py", "tests/test_soundness.py")  # fmt: skip
KERNELS = "hilloc/geometry/_kernels.py"
PIPELINE_TESTS = ("tests/test_mutants.py", "tests/test_pipeline.py", "tests/test_soundness.py")


@dataclass(frozen=True)
class HandMutant:
    name: str
    path: str
    old: str
    new: str
    tests: tuple[str, ...]
    justified: bool = False  # known to survive; the reason (or why it is open) is in docs/mutation.md


MUTANTS = (
    HandMutant("interval_down_unrounded", "hilloc/geometry/interval.py",
               "    for _ in range(steps):\n        x = math.nextafter(x, -_INF)\n    return x",
               "    return x", GEOMETRY_TESTS),
    HandMutant("interval_up_unrounded", "hilloc/geometry/interval.py",
               "    for _ in range(steps):\n        x = math.nextafter(x, _INF)\n    return x",
               "    return x", GEOMETRY_TESTS),
    HandMutant("interval_libm_ulps_0", "hilloc/geometry/interval.py",
               "_LIBM_ULPS = 2", "_LIBM_ULPS = 0", GEOMETRY_TESTS),
    HandMutant("late_fold_first_predict_deleted", "hilloc/live/pipeline.py",
               "        self.localizer.predict(late_by)  # back in time",
               "        pass  # back in time", PIPELINE_TESTS),
    HandMutant("late_fold_second_predict_deleted", "hilloc/live/pipeline.py",
               "        self.localizer.predict(late_by)\n        self.late_updates += 1",
               "        self.late_updates += 1", PIPELINE_TESTS),
    HandMutant("scan_spread_slack_0", "hilloc/live/pipeline.py",
               "motion_slack_m=_moved_at_most(v_max, t - d.time_s)", "motion_slack_m=0.0", PIPELINE_TESTS),
    HandMutant("clip_tol_0", "hilloc/geometry/polygon.py",
               "tol = _CLIP_REL_TOL * max(self._scale(), other._scale())", "tol = 0.0", GEOMETRY_TESTS),
    HandMutant("kernel_clip_tol_0", KERNELS, "CLIP_REL_TOL = 1e-12", "CLIP_REL_TOL = 0.0", GEOMETRY_TESTS),
    HandMutant("kernel_crossing_uncertified", KERNELS,
               "            return (1, px, py) if o < 0 else (0, 0.0, 0.0)", "            return (1, cx, cy)",
               GEOMETRY_TESTS),
    HandMutant("kernel_sum_corners_unrounded", KERNELS,
               "                x = np.nextafter(sx, np.inf) if err_x > 0 else sx", "                x = sx",
               GEOMETRY_TESTS),
    HandMutant("kernel_expansion_tail_dropped", KERNELS, "        m = _grow(e, m, sign * lo)\n", "",
               GEOMETRY_TESTS),
    HandMutant("kernel_exact_range_unchecked", KERNELS, "    return a == 0.0 or (_TINY <= a <= _HUGE)",
               "    return True", GEOMETRY_TESTS),
    HandMutant("kernel_repair_winding_unchecked", KERNELS, "    if _winds_once(out, m):", "    if True:",
               GEOMETRY_TESTS),
    HandMutant("kernel_bearing_margin_0", KERNELS, "    margin = 8 * tol / dmin + 16 * _EPS * 2 * math.pi",
               "    margin = 0.0", GEOMETRY_TESTS),
    HandMutant("bearing_margin_0", "hilloc/geometry/polygon.py",
               "margin = 8 * tol / dmin + 16 * _EPS * 2 * math.pi", "margin = 0.0", GEOMETRY_TESTS, justified=True),
    HandMutant("bearing_margin_relative_term_0", "hilloc/geometry/polygon.py",
               "margin = 8 * tol / dmin + 16 * _EPS * 2 * math.pi", "margin = 16 * _EPS * 2 * math.pi",
               GEOMETRY_TESTS, justified=True),
    HandMutant("guard_0", "hilloc/geometry/polygon.py", "GUARD = 1e-9", "GUARD = 0.0", GEOMETRY_TESTS),
    HandMutant("guard_rel_0", "hilloc/geometry/polygon.py", "GUARD_REL = 64 * 2.0**-53", "GUARD_REL = 0.0",
               GEOMETRY_TESTS),
    HandMutant("arc_wrap_slack_0", "hilloc/geometry/arc.py", "_WRAP_SLACK = 1e-15", "_WRAP_SLACK = 0.0",
               GEOMETRY_TESTS),
    HandMutant("orient_filter_0", KERNELS,
               "ORIENT_FILTER = (3.0 + 16.0 * _EPS) * _EPS * (1.0 + 4 * _EPS)", "ORIENT_FILTER = 0.0",
               GEOMETRY_TESTS),
    HandMutant("cross_filter_0", KERNELS,
               "CROSS_FILTER = (4.0 + 32.0 * _EPS) * _EPS * (1.0 + 4 * _EPS)", "CROSS_FILTER = 0.0",
               GEOMETRY_TESTS),
)  # fmt: skip


def run(mutant: HandMutant, without: Sequence[str] = ()) -> tuple[bool, float, str]:
    """Apply the mutant to a copy of the tree and run its tests; (killed, seconds, failed test)."""
    with tempfile.TemporaryDirectory(prefix=f"hand-mutant-{mutant.name}-") as tmp:
        tree = Path(tmp)
        for part in ("hilloc", "tests", "hardware", "calibration", "pyproject.toml"):
            src = ROOT / part
            if src.is_dir():
                shutil.copytree(src, tree / part, ignore=shutil.ignore_patterns("__pycache__"))
            else:
                shutil.copy2(src, tree / part)
        target = tree / mutant.path
        text = target.read_text()
        if text.count(mutant.old) != 1:
            raise SystemExit(f"{mutant.name}: {mutant.path} has {text.count(mutant.old)} copies of the text to mutate")
        target.write_text(text.replace(mutant.old, mutant.new))
        start = time.perf_counter()
        tests = [t for t in mutant.tests if t not in without]
        proc = subprocess.run(
            [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", *tests],
            cwd=tree, env={**os.environ, "PYTHONPATH": str(tree)},
            capture_output=True, text=True,
        )  # fmt: skip
        if proc.returncode not in (0, 1):
            raise SystemExit(f"{mutant.name}: pytest exited {proc.returncode}\n{proc.stdout[-3000:]}")
        failed = [line.split()[1] for line in proc.stdout.splitlines() if line.startswith("FAILED ")]
        return proc.returncode == 1, time.perf_counter() - start, (failed or [""])[0]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", help="run only the mutants whose name contains one of these")
    parser.add_argument("--without", action="append", default=[], metavar="TEST_FILE",
                        help="leave this test file out (e.g. tests/test_mutants.py: what the older tests kill)")
    args = parser.parse_args()
    selected = [m for m in MUTANTS if not args.names or any(n in m.name for n in args.names)]
    unexpected = 0
    for mutant in selected:
        killed, seconds, failed = run(mutant, args.without)
        verdict = "killed" if killed else ("survived (justified)" if mutant.justified else "SURVIVED")
        unexpected += not killed and not mutant.justified
        print(f"{mutant.name:34s} {verdict:20s} {seconds:6.1f} s  {failed}", flush=True)
    return 1 if unexpected else 0


if __name__ == "__main__":
    sys.exit(main())

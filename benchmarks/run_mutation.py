"""Mutation testing of the core with mutmut 3, by hand (slow: not in CI). See benchmarks/mutation.md.

The tree (this repository, or another checkout such as the baseline) is copied to a work
directory, its ``[tool.mutmut]`` section is replaced by the one of the chosen scope (which
files to mutate, which fast tests to run), and ``mutmut run --max-children 1`` runs there. mutmut
runs, for each mutant, only the selected tests that call the mutated function.

    python benchmarks/run_mutation.py --scope core                 # geometry + pipeline, every mutant
    python benchmarks/run_mutation.py --scope core --sample 150    # a seeded random sample per module
    python benchmarks/run_mutation.py --tree /work/wt/baseline --scope core --sample 150 --workdir /tmp/m-before

Prints killed / survived / timeout / no tests per module and writes ``survivors.txt`` (one mutant
name per line; ``mutmut show NAME`` in the work directory prints its diff).
"""

from __future__ import annotations

import argparse
import json
import os
import random
import re
import shutil
import subprocess
import sys
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

SCOPES = {
    # The soundness-relevant core: every set operation, interval, arc, and the live fold.
    "core": {
        # The compiled kernels are not mutated in place (mutmut's trampolines do not compile
        # under numba); the bit-for-bit tests of test_kernels.py see their reference twins'.
        "mutate": ["hilloc/geometry/arc.py", "hilloc/geometry/interval.py", "hilloc/geometry/polygon.py",
                   "hilloc/geometry/predicates.py", "hilloc/live/pipeline.py", "hilloc/perception/sweep.py"],
        "tests": ["tests/test_mutants.py", "tests/test_interval.py", "tests/test_arc.py", "tests/test_polygon.py",
                  "tests/test_kernels.py", "tests/test_predicates.py", "tests/test_soundness.py",
                  "tests/test_pipeline.py", "tests/test_streaming.py", "tests/test_qrelaxed_window.py",
                  "tests/test_review_findings.py",
                  "tests/test_review2_findings.py", "tests/test_review3_findings.py",
                  "tests/test_review4_findings.py", "tests/test_review6_findings.py",
                  "tests/test_review9_findings.py"],
    },
    "estimators": {
        "mutate": ["hilloc/estimators/set_theoretic.py", "hilloc/estimators/motion.py",
                   "hilloc/estimators/correspondence.py", "hilloc/estimators/types.py"],
        "tests": ["tests/test_mutants.py", "tests/test_soundness.py", "tests/test_correspondence.py",
                  "tests/test_localizer.py"],
    },
    "fit": {
        "mutate": ["hilloc/calibration/fit.py"],
        "tests": ["tests/test_mutants.py", "tests/test_calibration.py"],
    },
}  # fmt: skip
SCOPES["all"] = {
    "mutate": [p for s in SCOPES.values() for p in s["mutate"]],
    "tests": list(dict.fromkeys(t for s in SCOPES.values() for t in s["tests"])),
}
#: Tests too slow to run once per mutant (over 5 s each under mutmut's tracing); their
#: properties are covered by faster tests of the same files.
SLOW_TESTS = [
    "tests/test_soundness.py::test_a_thousand_steps_without_growth_stay_sound",
    "tests/test_localizer.py::test_vehicle_latent_correspondence_contains_truth",
    "tests/test_calibration.py::test_cli_writes_a_calibration_live_reads_and_replay_contains_the_truth",
    # copies the geometry's sources into a fresh package: under mutmut those are its trampolines
    "tests/test_review3_findings.py::test_cached_kernels_keep_stale_predicate_constants",
    # read docs/, which the run does not copy
    "tests/test_review3_findings.py::test_soundness_proofs_describe_the_code_the_localizer_runs",
    "tests/test_review4_findings.py::test_soundness_rules_describe_the_kernels_and_the_walk_as_coded",
]
STATUS = {1: "killed", 3: "killed", 0: "survived", 33: "no tests", 5: "no tests", 36: "timeout", -24: "timeout",
          24: "timeout", 152: "timeout", 255: "timeout", None: "not checked"}  # fmt: skip


def toml_list(items: list[str]) -> str:
    return "[" + ", ".join(json.dumps(i) for i in items) + "]"


def prepare(tree: Path, workdir: Path, scope: dict) -> None:
    """A copy of ``tree`` in ``workdir`` whose pyproject holds the scope's mutmut config."""
    if workdir.exists():
        shutil.rmtree(workdir)
    workdir.mkdir(parents=True)
    for part in ("hilloc", "tests", "hardware", "calibration", "pyproject.toml"):
        src = tree / part
        if src.is_dir():
            shutil.copytree(src, workdir / part, ignore=shutil.ignore_patterns("__pycache__"))
        elif src.exists():
            shutil.copy2(src, workdir / part)
    tests = [t for t in scope["tests"] if (workdir / t).exists()]
    deselect = [arg for t in SLOW_TESTS if (workdir / t.split("::")[0]).exists() for arg in ("--deselect", t)]
    pyproject = workdir / "pyproject.toml"
    text = re.sub(r"\n# Mutation testing.*?(?=\n\[(?!tool\.mutmut)|\Z)", "", pyproject.read_text(), flags=re.S)
    text = re.sub(r"\n\[tool\.mutmut\].*?(?=\n\[|\Z)", "", text, flags=re.S)
    text += (
        "\n[tool.mutmut]\n"
        'source_paths = ["hilloc"]\n'
        'also_copy = ["hardware", "calibration"]\n'
        f"only_mutate = {toml_list(scope['mutate'])}\n"
        f"pytest_add_cli_args_test_selection = {toml_list(tests + deselect)}\n"
        'pytest_add_cli_args = ["-p", "no:cacheprovider"]\n'
        "timeout_multiplier = 3.0\n"
        "use_git_change_detection = false\n"
    )
    pyproject.write_text(text)


def mutmut(workdir: Path, *args: str, check: bool = True) -> None:
    env = {**os.environ, "PYTHONPATH": str(workdir)}
    proc = subprocess.run([sys.executable, "-m", "mutmut", *args], cwd=workdir, env=env,
                          stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)  # fmt: skip
    if check and proc.returncode != 0:
        raise SystemExit(f"mutmut {' '.join(args[:3])} failed ({proc.returncode}):\n{proc.stderr[-3000:]}")


def results(workdir: Path) -> dict[str, dict[str, int | None]]:
    """Exit code by mutant name, per mutated file."""
    out = {}
    for meta in sorted((workdir / "mutants" / "hilloc").rglob("*.py.meta")):
        codes = json.loads(meta.read_text())["exit_code_by_key"]
        if codes:
            out[str(meta.relative_to(workdir / "mutants"))[: -len(".meta")]] = codes
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tree", type=Path, default=ROOT, help="the checkout to mutate (default: this one)")
    parser.add_argument("--scope", choices=sorted(SCOPES), default="core")
    parser.add_argument("--sample", type=int, default=0, help="mutants per module, seeded (0: all)")
    parser.add_argument("--seed", type=int, default=9)
    parser.add_argument("--module", action="append", default=[], metavar="PATH",
                        help="sample only these mutated files (e.g. hilloc/geometry/polygon.py)")
    parser.add_argument("--workdir", type=Path, default=Path("/tmp/hilloc-mutation"))
    parser.add_argument("--rerun-survivors-of", type=Path, metavar="WORKDIR",
                        help="run only the survivors (and untested) of an earlier run (same code, new tests), "
                             "report its mutants with their new results")  # fmt: skip
    args = parser.parse_args()
    scope = SCOPES[args.scope]
    prepare(args.tree.resolve(), args.workdir, scope)
    # A first run with a pattern that matches no mutant generates the mutants (then stops).
    mutmut(args.workdir, "run", "--max-children", "1", "no-such-mutant", check=False)
    names_by_file = results(args.workdir)
    if not names_by_file:
        raise SystemExit(f"mutmut generated no mutants in {args.workdir}")
    chosen: list[str] = []
    rng = random.Random(args.seed)
    for path, names in names_by_file.items():
        if args.module and path not in args.module:
            continue
        names = sorted(names)
        chosen += rng.sample(names, min(args.sample, len(names))) if args.sample else names
    earlier = {}
    if args.rerun_survivors_of:
        merged = args.rerun_survivors_of / "results.json"  # an earlier rerun's merged results
        earlier = json.loads(merged.read_text()) if merged.exists() else results(args.rerun_survivors_of)
        chosen = [n for codes in earlier.values() for n, code in codes.items() if code is not None]
        rerun = [n for codes in earlier.values() for n, code in codes.items() if code in (0, 33)]
        missing = [n for n in rerun if not any(n in codes for codes in names_by_file.values())]
        if missing:
            raise SystemExit(f"the code changed since {args.rerun_survivors_of}: no mutant {missing[0]}")
        mutmut(args.workdir, "run", "--max-children", "1", *rerun)
    else:
        mutmut(args.workdir, "run", "--max-children", "1", *chosen)
    counts_by_file = {}
    survivors = []
    merged_codes = {}
    now = results(args.workdir)
    for path, codes in now.items():
        codes = {**earlier.get(path, {}), **{n: c for n, c in codes.items() if c is not None}}
        merged_codes[path] = {n: codes[n] for n in chosen if n in codes}
        counts_by_file[path] = Counter(STATUS.get(codes[n], f"exit {codes[n]}") for n in chosen if n in codes)
        survivors += [n for n in chosen if codes.get(n) == 0]
    (args.workdir / "survivors.txt").write_text("".join(f"{n}\n" for n in survivors))
    (args.workdir / "results.json").write_text(json.dumps(merged_codes, indent=1))
    print(f"tree {args.tree}  scope {args.scope}  sample {args.sample or 'all'} per module (seed {args.seed})")
    print(f"{'module':34s} {'mutants':>7s} {'killed':>7s} {'survived':>8s} "
          f"{'timeout':>7s} {'no tests':>8s} {'score':>6s}")
    total = Counter()
    for path, c in counts_by_file.items():
        total.update(c)
        print(_row(path, c))
    print(_row("total", total))
    return 0


def _row(name: str, c: Counter) -> str:
    n = sum(c.values())
    score = (c["killed"] + c["timeout"]) / n if n else 0.0
    return (f"{name:34s} {n:7d} {c['killed']:7d} {c['survived']:8d} {c['timeout']:7d} {c['no tests']:8d} "
            f"{100 * score:5.1f}%")  # fmt: skip


if __name__ == "__main__":
    sys.exit(main())

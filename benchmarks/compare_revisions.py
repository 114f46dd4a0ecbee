"""Lab and valet step times of this tree against another revision, in one run (by hand).

    python benchmarks/compare_revisions.py [--against REV] [--rounds N] [--steps N]

Checks REV (default: the first commit of the session's base, ``5fbdd27``) out into a
temporary git worktree, then alternates short runs of the two trees' ``bench_localizer``
step functions in subprocesses (so both see the same machine load), and prints per tree the
median and p99 of the lab step (3 lidars, 1 marker, sensors updated) and the valet step
(21 cameras, 4 markers), and the ratio this / REV.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
PROBE = """
import json, sys
sys.argv = ['bench']
sys.path.insert(0, 'benchmarks')
import bench_localizer as b
lab = b.lab_times({steps})
valet, _ = b.valet_times({valet_steps})
print(json.dumps({{"lab": list(map(float, lab)), "valet": list(map(float, valet))}}))
"""


def run(tree: Path, steps: int) -> dict[str, list[float]]:
    code = PROBE.format(steps=steps, valet_steps=max(20, steps // 6))
    out = subprocess.run([sys.executable, "-c", code], cwd=tree, env={"PYTHONPATH": str(tree), "PATH": ""},
                         capture_output=True, text=True, check=True)  # fmt: skip
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--against", default="5fbdd27")
    parser.add_argument("--rounds", type=int, default=4)
    parser.add_argument("--steps", type=int, default=300)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        other = Path(tmp) / "other"
        subprocess.run(["git", "worktree", "add", "--detach", str(other), args.against], cwd=ROOT, check=True,
                       capture_output=True)  # fmt: skip
        try:
            names = ("this", args.against)
            times: dict[str, dict[str, list[float]]] = {name: {"lab": [], "valet": []} for name in names}
            for _ in range(args.rounds):
                for name, tree in (("this", ROOT), (args.against, other)):
                    got = run(tree, args.steps)
                    for key in ("lab", "valet"):
                        times[name][key] += got[key]
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(other)], cwd=ROOT, check=True)
    for key in ("lab", "valet"):
        medians = {}
        for name in times:
            t = np.array(times[name][key])
            medians[name] = float(np.median(t))
            print(f"{key:<6} {name:<10} median {1e3 * medians[name]:8.3f} ms   p99 {1e3 * np.percentile(t, 99):8.3f} ms"
                  f"   ({len(t)} steps)")  # fmt: skip
        print(f"{key:<6} ratio this / {args.against}: x{medians['this'] / medians[args.against]:.2f}")


if __name__ == "__main__":
    main()

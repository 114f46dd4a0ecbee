"""Li et al. 2023, Sec. 6.2-6.4 with hilloc: single run, sensitivity sweeps, camera self-calibration.

    pip install matplotlib && python benchmarks/valet_evaluation.py [--runs 5] [--steps 60]

Writes PNG plots to docs/figures/ and prints the tables that docs/results.md holds. Every run
is seeded; both methods get the same measurements; the set method's containment is
asserted at every step (a failure stops the script), FastSLAM's is reported as measured.
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from hilloc.evaluation.valet import run_valet, summarize  # noqa: E402

FIGURES = Path("docs/figures")

# Sec. 6.3's sweeps: the parameter, the values, how they enter VehicleScenario.
SWEEPS = {
    "e_a (deg)": ([0.5, 1.0, 2.0, 4.0], lambda v: {"bearing_bound_rad": math.radians(v)}),
    "e_r (m)": ([0.05, 0.1, 0.2, 0.4], lambda v: {"range_bound_m": v}),
    "V(P_i(0)) (m^2)": ([0.25, 1.0, 4.0, 9.0], lambda v: {"marker_half_width_m": math.sqrt(v) / 2}),
    "e_v (m/s)": ([0.05, 0.1, 0.2, 0.4], lambda v: {"speed_bound_mps": v}),
    "e_delta (deg)": ([0.25, 0.5, 1.0, 2.0], lambda v: {"steering_bound_rad": math.radians(v)}),
}


def check_contained(steps, label: str) -> None:
    bad = [s.step for s in steps if not (s.set_method.body_contained and s.set_method.heading_contained)]
    if bad:
        raise SystemExit(f"{label}: the set method lost the truth at steps {bad}")


def single_run(steps: int) -> None:
    run = run_valet(steps, seed=0)
    check_contained(run, "single run")
    print("## Single run (seed 0)\n")
    print("```\n" + "\n".join(summarize(run)) + "\n```\n")
    k = [s.step for s in run]
    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    for name, colour in (("set_method", "tab:blue"), ("fastslam", "tab:green")):
        rows = [getattr(s, name) for s in run]
        axes[0].step(k, [r.body_contained + 0.02 * (name == "fastslam") for r in rows], color=colour, label=name)
        axes[0].step(k, [r.heading_contained - 0.04 + 0.02 * (name == "fastslam") for r in rows], "--",
                     color=colour, label=f"{name} heading")  # fmt: skip
        axes[1].plot(k, [r.m1 for r in rows], color=colour, label=name)
        axes[2].plot(k, [math.degrees(r.m2_rad) for r in rows], color=colour, label=name)
    axes[0].set_ylabel("body (-) / heading (--) contained")
    axes[1].set_ylabel("m1")
    axes[2].set_ylabel("m2 (deg)")
    axes[2].set_xlabel("step (dt = 0.5 s)")
    axes[0].legend()
    fig.tight_layout()
    fig.savefig(FIGURES / "valet_single_run.png", dpi=100)
    plt.close(fig)


def sweeps(runs: int, steps: int) -> None:
    print(f"## Sensitivity ({runs} seeded runs of {steps} steps per point; mean +- std)\n")
    fig, axes = plt.subplots(3, len(SWEEPS), figsize=(4 * len(SWEEPS), 9))
    for col, (label, (values, to_kwargs)) in enumerate(SWEEPS.items()):
        print(f"### {label}\n")
        print("| value | set m1 | FastSLAM m1 | set m2 (deg) | FastSLAM m2 (deg) | set body / heading contained "
              "| FastSLAM body / heading contained |")  # fmt: skip
        print("| --- | --- | --- | --- | --- | --- | --- |")
        stats = {"set_method": ([], [], [], []), "fastslam": ([], [], [], [])}
        for value in values:
            per = {"set_method": ([], [], [], []), "fastslam": ([], [], [], [])}
            for seed in range(runs):
                run = run_valet(steps, seed=seed, **to_kwargs(value))
                check_contained(run, f"{label} = {value}, seed {seed}")
                for name in per:
                    rows = [getattr(s, name) for s in run]
                    per[name][0].append(np.mean([r.m1 for r in rows]))
                    per[name][1].append(math.degrees(np.mean([r.m2_rad for r in rows])))
                    per[name][2].append(np.mean([r.body_contained for r in rows]))
                    per[name][3].append(np.mean([r.heading_contained for r in rows]))
            for name in per:
                for q in range(4):
                    stats[name][q].append((np.mean(per[name][q]), np.std(per[name][q])))
            s, f = per["set_method"], per["fastslam"]
            print(f"| {value} | {np.mean(s[0]):.3f} +- {np.std(s[0]):.3f} | {np.mean(f[0]):.3f} +- {np.std(f[0]):.3f} "
                  f"| {np.mean(s[1]):.2f} +- {np.std(s[1]):.2f} | {np.mean(f[1]):.2f} +- {np.std(f[1]):.2f} "
                  f"| {100 * np.mean(s[2]):.1f} / {100 * np.mean(s[3]):.1f} % "
                  f"| {100 * np.mean(f[2]):.1f} / {100 * np.mean(f[3]):.1f} % |")  # fmt: skip
        print()
        for row, metric in enumerate(("m1", "m2 (deg)")):
            for name, colour in (("set_method", "tab:blue"), ("fastslam", "tab:green")):
                mean = [m for m, _ in stats[name][row]]
                std = [sd for _, sd in stats[name][row]]
                axes[row, col].errorbar(values, mean, yerr=std, color=colour, label=name, capsize=3)
            axes[row, col].set_xlabel(label)
            axes[row, col].set_ylabel(metric)
        for name, colour in (("set_method", "tab:blue"), ("fastslam", "tab:green")):
            for q, style, what in ((2, "-", "body"), (3, "--", "heading")):
                mean = [100 * m for m, _ in stats[name][q]]
                axes[2, col].plot(values, mean, style, color=colour, marker="o", label=f"{name} {what}")
        axes[2, col].set_xlabel(label)
        axes[2, col].set_ylabel("contained (% of steps)")
        axes[2, col].set_ylim(-5, 105)
    axes[0, 0].legend()
    axes[2, 0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(FIGURES / "valet_sensitivity.png", dpi=100)
    plt.close(fig)


def particle_sweep(runs: int, steps: int) -> None:
    """FastSLAM as its community would run it: 100, 1,000, 10,000 particles; the first
    comparison's setting (variance-matched Gaussian, no roughening) against the default
    (likelihood tempered x2, roughening K = 0.2) and the soft uniform likelihood."""
    variants = {
        "Gaussian, no roughening (first comparison)": {"temper": 1.0, "roughening": 0.0},
        "Gaussian tempered x2 + roughening (default)": {},
        "soft uniform + roughening": {"likelihood": "uniform"},
    }
    print(f"## FastSLAM baseline: particles and likelihood ({runs} seeded runs of {steps} steps; mean)\n")
    print("| FastSLAM | particles | body contained | heading contained | m1 | m2 (deg) | ms/step |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    set_rows = []
    for label, options in variants.items():
        for particles in (100, 1000, 10000):
            rows = []
            for seed in range(runs):
                run = run_valet(steps, seed=seed, particles=particles, fastslam_options=options)
                check_contained(run, f"{label}, {particles} particles, seed {seed}")
                rows.extend(s.fastslam for s in run)
                set_rows.extend(s.set_method for s in run)
            print(f"| {label} | {particles} | {100 * np.mean([r.body_contained for r in rows]):.1f} % "
                  f"| {100 * np.mean([r.heading_contained for r in rows]):.1f} % | {np.mean([r.m1 for r in rows]):.3f} "
                  f"| {math.degrees(np.mean([r.m2_rad for r in rows])):.2f} "
                  f"| {1000 * np.median([r.seconds for r in rows]):.1f} |")  # fmt: skip
    print(f"| (set method, same runs) | | {100 * np.mean([r.body_contained for r in set_rows]):.1f} % "
          f"| {100 * np.mean([r.heading_contained for r in set_rows]):.1f} % | {np.mean([r.m1 for r in set_rows]):.3f} "
          f"| {math.degrees(np.mean([r.m2_rad for r in set_rows])):.2f} "
          f"| {1000 * np.median([r.seconds for r in set_rows]):.1f} |\n")  # fmt: skip


def self_calibration(steps: int) -> None:
    """Sec. 6.4: camera position boxes of 25 m^2 and heading intervals of 20 deg at the start."""
    run = run_valet(steps, seed=0, sensor_half_width_m=2.5, sensor_heading_half_width_rad=math.radians(10.0))
    check_contained(run, "self-calibration")
    areas = np.array([s.camera_areas_m2 for s in run])
    widths = np.degrees(np.array([s.camera_heading_widths_rad for s in run]))
    print("## Camera self-calibration (Sec. 6.4; seed 0)\n")
    print(f"camera position set area: median {np.median(areas[0]):.2f} m^2 after the first step, "
          f"{np.median(areas[-1]):.3f} m^2 after {steps} (min {areas[-1].min():.4f}, max {areas[-1].max():.2f}); "
          f"heading width median {np.median(widths[0]):.1f} deg -> {np.median(widths[-1]):.2f} deg\n")  # fmt: skip
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    axes[0].semilogy(areas)
    axes[0].set_ylabel("camera position set area (m^2)")
    axes[1].plot(widths)
    axes[1].set_ylabel("camera heading width (deg)")
    for ax in axes:
        ax.set_xlabel("step")
    fig.tight_layout()
    fig.savefig(FIGURES / "valet_self_calibration.png", dpi=100)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--steps", type=int, default=60)
    args = parser.parse_args()
    FIGURES.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    single_run(args.steps)
    sweeps(args.runs, args.steps)
    particle_sweep(min(args.runs, 3), args.steps)
    self_calibration(args.steps)
    print(f"(all of the above: {time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()

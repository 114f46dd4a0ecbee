"""Figures for docs/results.md: Calafiore 2005 Fig. 4-5 redrawn from one seeded run.

    pip install matplotlib && python benchmarks/calafiore_figures.py [--sim 2] [--seed 0] [--v-max 0.2]
        [--readings each|joint]

(a) Positions relative to the nominal path at the update instants: the truth (crosses), the
guaranteed set, the paper's L_c = 0 set and the EKF's 99 % ellipsoid, each drawn as the hull of
the positions of points on the ellipsoid's surface. (b) Heading theta relative to the nominal
heading: the truth and each method's interval (the ellipsoid's shadow on theta), over time.
Writes docs/figures/calafiore_sim<N>.png (with a non-default ``--v-max`` or ``--readings``:
calafiore_sim<N>_v<V>_<readings>.png).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from hilloc.simulation import calafiore as cal  # noqa: E402

STYLE = {
    "robust": ("tab:blue", "guaranteed (L_c bounded)"),
    "robust_paper_lc0": ("tab:green", "paper (L_c = 0)"),
    "ekf": ("tab:orange", "EKF 99 % (r = 3.5)"),
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sim", type=int, default=2, choices=(1, 2))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--v-max", type=float, default=cal.V_MAX_MPS, help="the nominal path's top speed (m/s)")
    parser.add_argument("--readings", choices=("each", "joint"), default="each", help="as hilloc ellipsoid's")
    args = parser.parse_args()
    _results, trace = cal.run_once(args.sim, args.seed, tuple(STYLE), args.v_max,
                                   joint_readings=args.readings == "joint")  # fmt: skip
    fig, (ax_xy, ax_th) = plt.subplots(1, 2, figsize=(13, 5))
    steps = range(cal.UPDATE_EVERY - 1, cal.HORIZON_STEPS, cal.UPDATE_EVERY * 2)
    for k in steps:
        nominal = cal.from_chained(trace.nominal[k])[:2]
        truth = cal.from_chained(trace.truth[k])[:2] - nominal
        for name, (color, label) in STYLE.items():
            outline = np.array(cal.position_outline(trace.sets[name][k])) - nominal
            ax_xy.plot(outline[:, 0] + k / 10, outline[:, 1], color=color, lw=1, label=label if k == steps[0] else None)
        ax_xy.plot(truth[0] + k / 10, truth[1], "kx", label="truth" if k == steps[0] else None)
    ax_xy.set_xlabel("x1 - nominal (m), successive updates shifted by k / 10 m")
    ax_xy.set_ylabel("x2 - nominal (m)")
    ax_xy.set_title(f"simulation {args.sim} (nu_max {args.v_max} m/s, readings {args.readings}): "
                    "position sets at every other update")  # fmt: skip
    ax_xy.legend(loc="upper left", fontsize=8)
    ax_xy.set_aspect("equal", adjustable="datalim")
    t = np.arange(1, cal.HORIZON_STEPS + 1) * cal.PERIOD_S
    nominal_theta = np.array([-n[0] for n in trace.nominal])
    ax_th.plot(t, np.degrees([-xi[0] for xi in trace.truth] - nominal_theta), "k.", ms=3, label="truth")
    for name, (color, label) in STYLE.items():
        centre = np.array([-e.center[0] for e in trace.sets[name]]) - nominal_theta
        half = np.array([math.sqrt(e.shape[0, 0]) for e in trace.sets[name]])
        ax_th.fill_between(
            t, np.degrees(centre - half), np.degrees(centre + half), color=color, alpha=0.25, label=label
        )
    ax_th.set_xlabel("t (s)")
    ax_th.set_ylabel("theta - nominal (deg)")
    ax_th.set_title("heading intervals")
    ax_th.legend(loc="upper left", fontsize=8)
    default = args.v_max == cal.V_MAX_MPS and args.readings == "each"
    suffix = "" if default else f"_v{args.v_max:g}_{args.readings}"
    out = Path("docs/figures") / f"calafiore_sim{args.sim}{suffix}.png"
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()

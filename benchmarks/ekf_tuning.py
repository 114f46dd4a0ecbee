"""The lab EKF's containment and area for several motion models and Q, replayed on one raw log.

    python benchmarks/ekf_tuning.py LOG.mcap [--accel 0.01,0.02,0.05,0.1] [--walk 3.5,1.414]

Each run is `hilloc replay LOG --estimators polytope,ekf` with the EKF set up as given
(``EkfLabLocalizer``): a nearly-constant-velocity model with white acceleration sigma_a
(``--accel``, m/s^2; the default is v_max / 5 s), or a random walk with v_max dt = k sigma
(``--walk``; Calafiore's conversion is k = 3.5); R is Calafiore's (bound = 3.5 sigma) in all.
Prints, per setting, the steps the ground truth decided, the fraction of them inside the 99 %
ellipse, the undecided steps and the mean area.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path
from unittest import mock

from hilloc.estimators import ellipsoidal_lab
from hilloc.live.service import replay


def run(log: Path, **setup) -> dict:
    original = ellipsoidal_lab.EkfLabLocalizer.__init__

    def tuned(self, lidars, max_speed_mps, mean, covariance, **_ignored):
        original(self, lidars, max_speed_mps, mean, covariance, **setup)

    with mock.patch.object(ellipsoidal_lab.EkfLabLocalizer, "__init__", tuned), tempfile.TemporaryDirectory() as tmp:
        summary, *_ = replay(log, Path(tmp) / "r.rrd", estimators=("polytope", "ekf"))
    return summary.estimators["ekf"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("log", type=Path)
    parser.add_argument("--accel", default="0.01,0.02,0.05,0.1", help="constant-velocity sigma_a values (m/s^2)")
    parser.add_argument("--walk", default="3.5,1.414", help="random-walk k values (v_max dt = k sigma)")
    args = parser.parse_args()
    settings = [(f"random walk, k = {k}", {"motion": "random-walk", "bound_to_sigma": (float(k), 3.5)})
                for k in args.walk.split(",") if k]  # fmt: skip
    settings += [(f"constant velocity, sigma_a = {a}", {"accel_sigma_mps2": float(a)})
                 for a in args.accel.split(",") if a]  # fmt: skip
    print(f"{args.log}: EKF 99 % ellipse")
    print(f"{'EKF':36s} {'decided':>8s} {'contained':>10s} {'undecided':>10s} {'mean area (m2)':>15s}")
    for label, setup in settings:
        e = run(args.log, **setup)
        share = e["contained"] / e["checked"] if e["checked"] else float("nan")
        print(f"{label:36s} {e['checked']:8d} {100 * share:9.1f}% {e['undecided']:10d} {e['area_m2']['mean']:15.4f}")


if __name__ == "__main__":
    main()

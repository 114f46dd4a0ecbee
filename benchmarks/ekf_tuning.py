"""The lab EKF's containment and area for several Q and R conversions, replayed on one raw log.

    python benchmarks/ekf_tuning.py LOG.mcap [--motion 3.5,1.414,1,0.7] [--measurement 3.5]

Each run is `hilloc replay LOG --estimators polytope,ekf` with the EKF's (motion, measurement)
bound / sigma set (``EkfLabLocalizer(bound_to_sigma=...)``; the default is (sqrt 2, 3.5),
Calafiore's conversion is (3.5, 3.5)). Prints, per setting, the steps the ground truth decided,
the fraction of them inside the 99 % ellipse, the undecided steps and the mean area.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path
from unittest import mock

from hilloc.estimators import ellipsoidal_lab
from hilloc.live.service import replay


def run(log: Path, motion: float, measurement: float) -> dict:
    original = ellipsoidal_lab.EkfLabLocalizer.__init__

    def tuned(self, lidars, max_speed_mps, mean, covariance, bound_to_sigma=None):
        original(self, lidars, max_speed_mps, mean, covariance, (motion, measurement))

    with mock.patch.object(ellipsoidal_lab.EkfLabLocalizer, "__init__", tuned), tempfile.TemporaryDirectory() as tmp:
        summary, *_ = replay(log, Path(tmp) / "r.rrd", estimators=("polytope", "ekf"))
    return summary.estimators["ekf"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("log", type=Path)
    parser.add_argument("--motion", default="3.5,1.414,1,0.7", help="motion bound / sigma values")
    parser.add_argument("--measurement", default="3.5", help="measurement bound / sigma values")
    args = parser.parse_args()
    print(f"{args.log}: EKF 99 % ellipse")
    print(f"{'Q: bound/sigma':>15s} {'R: bound/sigma':>15s} {'decided':>8s} {'contained':>10s} {'undecided':>10s} "
          f"{'mean area (m2)':>15s}")  # fmt: skip
    for measurement in (float(v) for v in args.measurement.split(",")):
        for motion in (float(v) for v in args.motion.split(",")):
            e = run(args.log, motion, measurement)
            share = e["contained"] / e["checked"] if e["checked"] else float("nan")
            print(f"{motion:15.3f} {measurement:15.3f} {e['checked']:8d} {100 * share:9.1f}% {e['undecided']:10d} "
                  f"{e['area_m2']['mean']:15.4f}")  # fmt: skip


if __name__ == "__main__":
    main()

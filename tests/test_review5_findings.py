"""Counterexamples from the fifth adversarial review: the q-relaxed update over a window of lidar
updates and the side estimators (main at a2d2d30).

Each test is one concrete, deterministic input and fails on the code under review. Containment
is decided exactly (``exact_oracle.contains``: fractions.Fraction on the float vertices).
"""

import math
from dataclasses import replace

import numpy as np
import pytest

from hilloc.config import QRelaxedUpdate, load_calibration, load_hardware
from hilloc.live.pipeline import LabPipeline
from hilloc.perception.bar_detector import BarDetection

from exact_oracle import contains


@pytest.fixture(scope="module")
def lab():
    hardware = load_hardware("hardware/lab.toml")
    return hardware, load_calibration("calibration/lab.toml", hardware)


def _seen(calibration, lidar_id: str, point, time_s: float) -> BarDetection:
    """A noise-free detection of ``point`` by the lidar at its calibrated pose."""
    c = calibration.lidar(lidar_id)
    dx, dy = point[0] - c.x_m, point[1] - c.y_m
    bearing = math.remainder(math.atan2(dy, dx) - c.heading_rad, 2 * math.pi)
    return BarDetection(lidar_id, bearing, math.hypot(dx, dy), time_s, 5)


#: The robot stands still at MARKER. A chair leg CLUTTER stands 0.2 m from it towards lidar2, inside
#: lidar1's sector of the marker and 0.2 m nearer lidar2 than the marker (so lidar2's sector of the
#: leg excludes the marker). A lidar that reports CLUTTER is a wrong update; one that reports MARKER
#: (noise-free, at its calibrated pose) a right one.
MARKER = (0.0, -0.3)


def _clutter(calibration, towards: str, distance_m: float = 0.2):
    c = calibration.lidar(towards)
    ux, uy = MARKER[0] - c.x_m, MARKER[1] - c.y_m
    n = math.hypot(ux, uy)
    return (MARKER[0] - ux / n * distance_m, MARKER[1] - uy / n * distance_m)


# ----- a fold older than max_lag_s is skipped, so the window is no longer "the last k updates" ----
def test_a_too_late_fold_lets_w31_hold_while_the_window_holds_two_wrong_updates(lab):
    """W(3, 1) holds on the consecutive folds (right, wrong, right, right, wrong: every three in a
    row hold one wrong), but the third fold comes 1.5 s late and is skipped (``too_late``), so at
    the fifth fold the window is folds 2, 4, 5 with two wrong ones: every pair of the q-relaxed
    update holds a wrong constraint and the set, reported ok, no longer holds the still marker.
    The proof's "at least m - q of the window's m updates are right (W)" does not follow from W
    once a fold is left out of the window (docs/sivia.md, "The q-relaxed update over a window")."""
    hardware, calibration = lab
    relaxed = replace(calibration, qrelaxed_update=QRelaxedUpdate(window_updates=3, outliers=1))
    pipeline = LabPipeline(hardware, relaxed)
    leg = _clutter(calibration, "lidar2")
    plan = [("lidar1", MARKER, 10.0), ("lidar2", leg, 10.0), ("lidar3", MARKER, 8.5),
            ("lidar1", MARKER, 10.01), ("lidar2", leg, 10.02)]  # fmt: skip
    results = [pipeline.fold(lidar, [_seen(calibration, lidar, point, t)]) for lidar, point, t in plan]
    assert pipeline.too_late == 1 and all(r.status.ok for r in results)
    assert all(contains(r.state.markers[0], MARKER) for r in results)


def test_a_too_late_fold_keeps_a_wrong_latest_update_in_the_each_lidar_window(lab):
    """``window = "each_lidar"``, q = 1, max_lag_s = 0.05. lidar3 is fooled once (t = 10.00), then its
    next update (t = 10.02, the newest of lidar3 in fold order and in time) is right but folded
    0.08 s late, so skipped, and the window keeps lidar3's wrong one. When lidar2 is fooled at
    t = 10.12, W_each(1) holds (lidar1 right, lidar2 wrong, lidar3's latest right) but the window
    holds two wrong updates, and the set, reported ok, loses the still marker."""
    hardware, calibration = lab
    relaxed = replace(calibration, qrelaxed_update=QRelaxedUpdate(window_updates=None, outliers=1))
    pipeline = LabPipeline(hardware, relaxed, max_lag_s=0.05)
    leg = _clutter(calibration, "lidar2", 0.15)
    plan = [("lidar1", MARKER, 10.0), ("lidar3", leg, 10.0), ("lidar2", MARKER, 10.0), ("lidar1", MARKER, 10.10),
            ("lidar3", MARKER, 10.02), ("lidar1", MARKER, 10.11), ("lidar2", leg, 10.12)]  # fmt: skip
    results = [pipeline.fold(lidar, [_seen(calibration, lidar, point, t)]) for lidar, point, t in plan]
    assert pipeline.too_late == 1 and all(r.status.ok for r in results)
    assert all(contains(r.state.markers[0], MARKER) for r in results)


# ----- scan-wise, the lab's folds do not come in turn: a lidar that misses the bar folds nothing ---
def test_one_fooled_lidar_loses_the_truth_scan_wise_with_the_last_3_updates(lab):
    """docs/sivia.md: "The lab's three lidars complete their scans in turn, so under W(3, 1) one
    lidar may stay fooled for as long as it likes" and "scan-wise the lab's folds come in turn, so
    both windows hold the same three updates". The repository's own scenario (tests/
    test_qrelaxed_window.py: lidar3 fooled, leg near, scan-wise ``process``) with noise seed 3
    instead of 0: lidar1 finds no candidate in some scans (no fold), so the last 3 folds are
    lidar3 (fooled), lidar2, lidar3 (fooled), and the set is reported ok without the truth
    (2 folds here; seed 4 likewise, and sector-wise, revolution ends marked, seeds 3 and 4 lose
    it at 3 folds each; with the leg far the window empties the set 1 to 2 times per run, where the
    doc says it does neither). ``"each_lidar"`` keeps the truth in all these runs."""
    from test_qrelaxed_window import BEARING_BOUND, LEG_OFFSETS, RANGE_BOUND, run

    hardware, calibration = lab
    bounds = tuple(replace(c, bearing_bound_rad=BEARING_BOUND, range_bound_m=RANGE_BOUND) for c in calibration.lidars)
    relaxed = replace(calibration, lidars=bounds, qrelaxed_update=QRelaxedUpdate(window_updates=3, outliers=1))
    pipeline, steps = run(hardware, relaxed, LEG_OFFSETS["near"], seed=3)
    assert all(r.status.ok for r, _, _ in steps) and pipeline.reinitializations == 0
    assert all(inside for *_, inside in steps)


# ----- the sector-wise tests of the window learn the background from 10 sectors, not 10 scans -----
def test_the_qrelaxed_tests_sector_helper_marks_the_revolution_ends():
    """tests/test_qrelaxed_window.py's ``sectors`` copies the whole scan's ``ends_revolution`` (True)
    into all 8 sectors, so ``BackgroundModel.learn`` counts each sector as a scan: the
    sector-wise runs learn the background from 10 sectors (1.25 revolutions) instead of 10
    revolutions, unlike the live reader and tests/test_streaming.py. With noise seed 5 the plain
    sector-wise pipeline then folds a wall at 3.88 m as lidar1's first update, keeps a set
    without the truth from step 1 on, and its sector gate drops every later detection of the bar
    (5 folds in 40 revolutions, all without the truth). The sector-wise q-relaxed tests so run
    on a background the live loop never has."""
    from test_qrelaxed_window import sectors

    from hilloc.simulation.fooled import fooled_lidar_scans
    from hilloc.simulation.scene import Scene

    scan, _ = next(fooled_lidar_scans(1, np.random.default_rng(0), Scene(), None))
    assert [part.ends_revolution for part in sectors(scan)] == [False] * 7 + [True]


# ----- the ellipsoid's sector disk: its radius cancels catastrophically for tight bounds ------------
def test_the_sector_disk_holds_the_marker_for_tight_bounds():
    """``sector_disk`` computes reach^2 = rho^2 + r^2 - 2 rho r cos(e_a): for bounds small against the
    range (here 0.01 deg and 0.1 mm at 2.65 m) the three terms are ~7 m^2 and their difference
    ~1e-7 m^2, so rounding leaves a relative error of ~1e-8 in the reach, above its 1e-9 + 1e-12 m
    margin. The marker's datum is inside both bounds (decided exactly, as tests/test_comparison.py
    does, margin 5e-10 of the bounds), yet the disk misses it, and so does the ellipsoidal filter's
    set after the update, still flagged guaranteed (the update ends with the sector disk's
    intersection). Random corners with these bounds: 10 % of the disk misses at 1e-9 margin; with
    0.001 deg, 10 um, 18 %; none with the lab's 8.05 deg, 73 mm."""
    from test_comparison import _holds

    from hilloc.estimators.ellipsoidal_lab import EllipsoidalLabLocalizer, LidarPose, sector_disk
    from hilloc.estimators.ellipsoids import Ellipsoid
    from hilloc.estimators.types import Detection

    bearing_bound, range_bound = math.radians(0.01), 1e-4
    lidar = LidarPose(0.888, -1.211, 2.457, bearing_bound, range_bound)
    marker = np.array([-1.0063, 0.6465])
    detection = Detection(-0.09117173208104168, 2.6529508363015832)
    assert _holds(lidar, detection.range_m, "range", range_bound * (1 - 5e-10), marker)
    assert _holds(lidar, detection.bearing_rad, "bearing", bearing_bound * (1 - 5e-10), marker)
    filter_ = EllipsoidalLabLocalizer([lidar], 0.1, Ellipsoid(marker + 0.001, np.eye(2) * 0.01**2))
    status = filter_.update({0: [detection]})
    assert status.ok and filter_.state.guaranteed
    assert sector_disk(lidar, detection).contains(marker)
    assert filter_.state.ellipsoid.contains(marker)


# ----- the window's cost: C(k, q) subsets per fold, with no bound on k ------------------------------
def test_a_window_the_loop_cannot_fold_in_time_is_refused():
    """``qrelaxed_intersection`` enumerates every subset of k - q constraints: C(k, q) of them per fold.
    The loader takes any k >= 2 and q < k, so ``window_updates = 24, outliers = 12`` loads, and
    each fold of the live loop would intersect 2.7 million subsets (measured here: k = 14, q = 7
    takes 0.26 s per fold, k = 16, q = 8 1.06 s, against the lab's 16 folds per second; k = 24 has
    210 times as many subsets as k = 16). The loop stalls: refuse such a window with a one-line
    error (or bound the work per fold)."""
    from test_qrelaxed_window import CALIBRATION_HEAD

    from hilloc.config import ConfigError

    text = CALIBRATION_HEAD + "[qrelaxed_update]\nwindow_updates = 24\noutliers = 12\n"
    with pytest.raises(ConfigError, match="qrelaxed_update"):
        load_calibration("c.toml", text=text)

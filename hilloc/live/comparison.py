"""Several estimators on the same detections in the same loop (``--estimators``).

The polytope localizer is the lab pipeline itself (``LabPipeline``): its sets decide the
sweep's sector windows and the clutter gate, so it always runs. The ellipsoidal filter and
the EKF (``hilloc.estimators.ellipsoidal_lab``) are fed each batch the pipeline folds, as
it folds it (``LabPipeline.fold_listeners``): the same detections, each with its own
``motion_slack_m`` (how far the marker may have moved between the detection and the batch's
time), at the batch's time. Their timing rules are the pipeline's: the first batch updates
the initial set (the field's disk), a newer one is predicted to and updated, an older one
(late by up to ``max_lag_s``) is folded in with the estimator's ``fold_late``, older still is
left out (counted). A fault (no detection of the batch fits the ellipsoid) drops the batch
and keeps the prediction (Calafiore's fault rule, counted); the set grows with time until
the data fit again. The EKF never faults.

Each estimator's step is timed alone (``time.perf_counter`` around its predict + update);
the polytope's by ``TimedLocalizer`` around the pipeline's calls of its localizer, so the
figures compare estimators, not the sweep detector. Each step is judged against the ground
truth by the same reachable-set rule as the polytope (``hilloc.evaluation.ellipsoid_truth``).
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from hilloc.config import Calibration, Hardware
from hilloc.estimators.ellipsoidal_lab import (
    EkfLabLocalizer,
    EllipsoidalLabLocalizer,
    LabStepStatus,
    ball_around,
    lidar_pose_of,
)
from hilloc.estimators.ellipsoids import Ellipsoid
from hilloc.estimators.types import Detection
from hilloc.evaluation.ellipsoid_truth import judge_ellipse
from hilloc.evaluation.truth import INSIDE, OUTSIDE, UNDECIDED, GroundTruth
from hilloc.live.pipeline import _elapsed_at_most

ESTIMATORS = ("polytope", "ellipsoid", "ekf")
#: What each is, for the summary and the viewer's legend.
LABELS = {
    "polytope": "polytope (Li et al., guaranteed)",
    "ellipsoid": "ellipsoidal filter (Calafiore, guaranteed)",
    "ekf": "EKF 99 % ellipse (not a guarantee)",
}
KEPT = 100_000  # the newest areas and step times of each estimator (bounded memory)


def parse_estimators(text: str) -> tuple[str, ...]:
    """``polytope,ellipsoid,ekf`` -> the names in the order given; one-line error otherwise."""
    names = [n.strip() for n in text.split(",")]
    for name in names:
        if name not in ESTIMATORS:
            raise ValueError(f"--estimators: unknown estimator {name!r} in {text!r}; known: {', '.join(ESTIMATORS)}")
    if len(set(names)) != len(names):
        raise ValueError(f"--estimators: {text!r} names an estimator twice")
    return tuple(names)


@dataclass
class Tally:
    """One estimator's counts over a run (``record`` a step's verdict: INSIDE, OUTSIDE,
    UNDECIDED, or None when no truth decides it)."""

    steps: int = 0
    checked: int = 0
    contained: int = 0
    outside: int = 0  # proven outside
    undecided: int = 0
    unchecked: int = 0  # no truth on both sides, or truth inconsistent with v_max
    faults: int = 0
    too_late: int = 0
    late_folded: int = 0
    areas_m2: deque[float] = field(default_factory=lambda: deque(maxlen=KEPT))
    step_times_s: deque[float] = field(default_factory=lambda: deque(maxlen=KEPT))

    def record(self, verdict: str | None) -> None:
        if verdict is None:
            self.unchecked += 1
            return
        if verdict == UNDECIDED:
            self.undecided += 1
            return
        self.checked += 1
        self.contained += verdict == INSIDE
        self.outside += verdict == OUTSIDE

    def as_json(self) -> dict:
        areas = np.array(self.areas_m2) if self.areas_m2 else np.array([math.nan])
        ms = np.array(self.step_times_s) * 1000 if self.step_times_s else np.array([math.nan])
        return {
            "steps": self.steps, "checked": self.checked, "contained": self.contained,
            "outside": self.outside, "undecided": self.undecided, "faults": self.faults,
            "area_m2": {"mean": _number(np.mean(areas)), "median": _number(np.median(areas)),
                        "p95": _number(np.percentile(areas, 95))},
            "step_ms": {"median": _number(np.median(ms)), "p99": _number(np.percentile(ms, 99))},
        }  # fmt: skip

    def line(self, name: str) -> str:
        j = self.as_json()
        area, ms = j["area_m2"]["mean"], j["step_ms"]
        area_text = f"{area:.4f} m2" if area is not None else "-"
        ms_text = f"{ms['median']:.2f} / {ms['p99']:.2f} ms" if ms["median"] is not None else "-"
        extra = f", faults {self.faults} (batch dropped, prediction kept)" if name == "ellipsoid" else ""
        return (f"{LABELS[name]}: steps {self.steps}, checked {self.checked}: truth inside {self.contained}, "
                f"proven outside {self.outside}, undecided {self.undecided}{extra}; mean area {area_text}; "
                f"step median / p99 {ms_text}")  # fmt: skip


def _number(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


class TimedLocalizer:
    """The pipeline's polytope localizer, with the time spent in its steps added up
    (``take_s`` returns and clears it); everything else is passed through."""

    TIMED = ("predict", "update", "restore", "intersect_markers", "reinitialize")

    def __init__(self, localizer) -> None:
        self._localizer = localizer
        self.spent_s = 0.0

    def __getattr__(self, name):
        attribute = getattr(self._localizer, name)
        if name not in self.TIMED:
            return attribute

        def timed(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return attribute(*args, **kwargs)
            finally:
                self.spent_s += time.perf_counter() - t0

        return timed

    def take_s(self) -> float:
        spent, self.spent_s = self.spent_s, 0.0
        return spent


@dataclass(frozen=True)
class EstimatorStep:
    """One side estimator's set after a pipeline step."""

    name: str
    step: int
    time_s: float
    ellipse: Ellipsoid
    ok: bool
    cause: str | None
    step_s: float


class SideEstimators:
    """The ellipsoidal filter and/or the EKF next to the pipeline (see the module doc)."""

    def __init__(self, names: Sequence[str], hardware: Hardware, calibration: Calibration,
                 max_lag_s: float = 1.0) -> None:  # fmt: skip
        lidars = [lidar_pose_of(calibration.lidar(h.lidar_id)) for h in hardware.lidars]
        v_max = calibration.max_speed_mps
        field_disk = ball_around(hardware.field_polygon)
        self.names = tuple(n for n in names if n != "polytope")
        self.estimators = {}
        for name in self.names:
            if name == "ellipsoid":
                self.estimators[name] = EllipsoidalLabLocalizer(lidars, v_max, field_disk)
            else:  # the EKF starts with its 99 % ellipse on the field's disk
                ekf = EkfLabLocalizer(lidars, v_max, field_disk.center, np.eye(2))
                ekf.restore(field_disk)
                self.estimators[name] = ekf
        self.tallies = {name: Tally() for name in self.names}
        self.max_lag_s = max_lag_s
        self.time_s: float | None = None
        self._batch: tuple[int, float, list[Detection]] | None = None
        self._pending: dict[int, list[EstimatorStep]] = {}

    def collect(self, lidar_index: int, time_s: float, detections: list[Detection]) -> None:
        """The pipeline's fold listener: keep the batch for ``run`` (the pipeline is pure and
        is not slowed by the other estimators)."""
        self._batch = (lidar_index, time_s, detections)

    def run(self, step: int) -> list[EstimatorStep]:
        """Fold the batch the pipeline just folded into each estimator; their steps."""
        if self._batch is None:
            return []
        index, t, detections = self._batch
        self._batch = None
        late_by = None
        if self.time_s is not None and t < self.time_s:
            late_by = _elapsed_at_most(self.time_s, t)
        too_late = late_by is not None and late_by > self.max_lag_s
        dt = None if self.time_s is None or late_by is not None else _elapsed_at_most(t, self.time_s)
        if late_by is None:
            self.time_s = t
        steps = []
        for name, estimator in self.estimators.items():
            t0 = time.perf_counter()
            if too_late:  # left out, as the pipeline does; the step shows the sets as they are
                status = LabStepStatus(True)
                self.tallies[name].too_late += 1
            elif late_by is not None:
                status = estimator.fold_late({index: detections}, late_by)
            else:
                if dt is not None:
                    estimator.predict(dt)
                status = estimator.update({index: detections})
            spent = time.perf_counter() - t0
            tally = self.tallies[name]
            tally.steps += 1
            tally.faults += not status.ok
            tally.late_folded += late_by is not None and not too_late and status.ok
            ellipse = estimator.state.ellipsoid if name == "ellipsoid" else estimator.state
            tally.areas_m2.append(ellipse.volume_2d())
            tally.step_times_s.append(spent)
            steps.append(EstimatorStep(name, step, self.time_s, ellipse, status.ok, status.cause, spent))
        self._pending[step] = steps
        return steps

    def judge(self, step: int, truth: GroundTruth | None, max_speed_mps: float) -> list[tuple[EstimatorStep, str]]:
        """Judge the side estimators' sets of a pipeline step (None: no truth will come);
        the (step, verdict) pairs decided."""
        out = []
        for s in self._pending.pop(step, []):
            check = None if truth is None else judge_ellipse(truth, s.time_s, s.ellipse, max_speed_mps)
            verdict = None if check is None or not check.consistent else check.marker
            self.tallies[s.name].record(verdict)
            if verdict is not None:
                out.append((s, verdict))
        return out

    def forget(self) -> None:
        """No more truth comes: every step still waiting is unchecked."""
        for step in list(self._pending):
            self.judge(step, None, 0.0)

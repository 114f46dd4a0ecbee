"""The live loop's functional core: lidar scans in, sets and checks out (no threads, no I/O).

Scan-wise (``process``, the reference the sector-wise fold is tested against): for each
completed scan, learn the background (first scans of each lidar), detect the marker bar,
``predict`` by the time since the last update and ``update`` with that lidar's detections.
Time is the detections' own time, never when the loop ran: the sets are updated at the
newest detection's time, and each older detection of the same scan enters with its bounds
widened by how far the marker may have moved since (v_max times the gap).

"The bar is among the candidates" is assumed of a window of samples only when the sweep passed
the marker's sector in it (the test ``stream`` uses, below): a revolution does not always pass
the bar. At the revolution's start angle a bar moving with the sweep is passed later each turn,
and a revolution can begin just after one pass and end just before the next (review 9: the
previous revolution's last sample and the next one's first hit it, none of its own; a chair leg
was its only candidate). So when the marker's sector is not inside the scan's sweep, the scan is
taken after as much of the lidar's previous scan as makes a pass (contiguous with it: no gap of
``MAX_GAP_S``); when not even both make one, the scan is not folded in (``unswept_scans``).

Out-of-order detections are the rule, not the exception: a lidar's scan completes up to a
revolution after the bar was seen, so a detection from one lidar is often older than the
last one folded in from another. Such a *late* detection (by ``lag`` seconds) is folded in
soundly with the omnidirectional motion bound: the current set grown by v_max * lag holds
where the marker was then; update that with the detection; grow it again by v_max * lag
and intersect with the current set. Nothing is reordered and nothing is dropped unless it
is older than ``max_lag_s`` (counted).

Streaming (``stream``): the samples are taken as they arrive, in sectors of a revolution,
and a ``SweepDetector`` closes each cluster as soon as the sweep has passed it. "The bar is
among the candidates" is then assumed per *sector* instead of per scan:

    The marker's sector of a lidar is the set of bearings (lidar frame) under which the
    marker can appear: from the lidar's position set to the marker set, less the lidar's
    heading arc, widened by the bearing bound. Each time the sweep passes a marker's
    sector, if the detector closed candidates there, the bar is among them.

It is implied by the scan-wise assumption whenever the sets hold the truth (the bar is in
its sector, so "among the scan's candidates" is "among the sector's"), and asks nothing
when the sector had no candidate, so a sector-wise update never contains less than the
scan-wise one. A closed cluster is kept for its sector only if it can be the marker: its
bearing arc (alpha + L_theta +- e_a, at its own time) meets the bearings from L_xy to the
marker set grown by v_max times the time between the sets and the cluster; else it is
provably clutter and dropped (counted as ``outside_sector``). The kept ones are folded in
together, each at its own time, once the window (the samples since the last fold) holds a
pass: the sector, taken of the marker set grown to hold the marker at every time of the
window, lies between the window's first sample and its newest one in the sweep's direction,
and no open cluster reaches into it (looked for every ``PASS_CHECK_SAMPLES`` samples of a
streamed chunk, not only at its end: a chunk ending near the bar's bearing, as whole revolutions
do, can hold the bar's next cluster open there at every end). Then the sweep's bearing minus the marker's went from
<= 0 to >= 0 within the window, so the beam met the bar in it, however the bar moved (a
sector of the marker's bearings *now* only, or "a whole turn wherever the sector is", lets a
marker moving with the sweep stay ahead of it: review 6). A sector of the whole circle (the
lidar may be inside the marker set) bounds no bearing: the window is then a whole turn plus
how far the marker's bearing may turn with the sweep meanwhile, v_max over the detector's
minimum range (``whole_turn_rad``: the marker is taken to stay at least that far from the
lidar; nearer, its samples are never foreground). How far the sweep has come is the net
turn of the sample angles (``SweepDetector.swept_rad``), never the sum of their forward steps
(the angles jitter within the per-sample noise, and those steps add up: review 6); the head's
angle at the window's first and newest sample is within that noise of theirs, so the sector
is widened by twice the noise and a whole turn takes twice the noise more of net turn. The
live service and replay use ``stream``. The sweep is taken to be continuous: a sector dropped
by a full reader queue (counted in the reader's ``scans_dropped``) could hide the bar's pass,
as a scan with missing samples could scan-wise; a break of ``MAX_GAP_S`` or more (an unplug)
is detected and the pass it cuts is not folded in (counted in ``sweep_breaks``).

An empty set (a bound or an assumption violated) is reported in the step's result, and the
marker set starts over (counted as a re-initialisation): from the positions that every lidar's
last scan but one allows (Kieffer et al. 2000's q-relaxed set inversion,
``hilloc.estimators.global_init``), or from the test field when none is consistent.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from hilloc.config import Calibration, Hardware
from hilloc.estimators import (
    Detection,
    LocalizerConfig,
    LocalizerState,
    OmnidirectionalMotion,
    RobotGeometry,
    SensorModel,
    SensorState,
    SetTheoreticLocalizer,
    StepStatus,
)
from hilloc.estimators.global_init import global_marker_set
from hilloc.estimators.qrelaxed import ConstraintWindow, WindowEntry, sensor_constraint
from hilloc.frames import LidarScan, join_sectors
from hilloc.geometry import Arc, ConvexPolygon, Interval, bearing_range, hull_of_arcs, warm_up
from hilloc.perception.bar_detector import BackgroundModel, BarDetection, DetectorConfig, detect_bars
from hilloc.perception.sweep import MAX_GAP_S, SAMPLE_SPACING_RAD, SweepDetector


@dataclass(frozen=True)
class StepResult:
    """What one scan did to the sets."""

    step: int
    lidar_id: str
    time_s: float  # the time the sets refer to (the newest detection folded in)
    detections: tuple[BarDetection, ...]
    status: StepStatus
    late_by_s: float  # > 0: the detections were older than the sets
    reinitialized: bool
    state: LocalizerState
    newest_sample_s: float  # the newest sample of the newest detection (its time_s if not known)


def _moved_at_most(v_max_mps: float, dt_s: float) -> float:
    """v_max * dt, rounded up (0 for dt = 0)."""
    return math.nextafter(v_max_mps * dt_s, math.inf) if dt_s > 0 else 0.0


def _elapsed_at_most(later_s: float, earlier_s: float) -> float:
    """An upper bound on the time from ``earlier_s`` to ``later_s`` (>= 0). Each is within 2
    ulps of the exact time it stands for (a detection's is the mean of its samples' times,
    summed exactly and divided: 1 ulp; the clock-offset correction: half an ulp more), and
    their difference rounds once more: at a monotonic clock's 2e7 s an ulp is 4 ns, which
    v_max times would take out of the sets' guard."""
    gap = later_s - earlier_s
    slack = 2.0 * (math.ulp(later_s) + math.ulp(earlier_s)) + math.ulp(gap)
    return max(0.0, math.nextafter(gap + slack, math.inf))


def fold_late(estimator, measurement, late_by: float):
    """Fold detections ``late_by`` seconds older than ``estimator``'s sets into them (any
    estimator with ``state``, ``predict``, ``update``, ``restore`` and ``intersect_markers``
    under the omnidirectional bound, symmetric in time): grow the sets back to where the
    markers were then, update, grow again, intersect with the current sets. Returns the
    status and whether the update itself went through; on an empty set nothing changes."""
    now = estimator.state
    estimator.predict(late_by)  # back in time
    status = estimator.update(measurement)
    if not status.ok:
        estimator.restore(now)
        return status, False
    estimator.predict(late_by)
    status = estimator.intersect_markers(now.markers, "a late detection and the current set")
    if not status.ok:
        estimator.restore(now)
    return status, True


def whole_turn_rad(v_max_mps: float, elapsed_s: float, min_range_m: float, jitter_rad: float) -> float:
    """The net turn of the sample angles that holds a pass over a marker that may be at any
    bearing: a whole turn, the angles' noise (``jitter_rad``), and how far the marker's bearing
    may have turned with the sweep in ``elapsed_s`` (v_max over the nearest it is seen from the
    lidar, the detector's minimum range); infinite without a minimum range."""
    if min_range_m <= 0.0:
        return math.inf
    return math.nextafter(2 * math.pi + jitter_rad + v_max_mps * elapsed_s / min_range_m, math.inf)


def _plus(gap_s: float, bound_s: float) -> float:
    """gap + bound, rounded up (the gap itself when there is no bound)."""
    return math.nextafter(gap_s + bound_s, math.inf) if bound_s > 0 else gap_s


def markers_sector(sensor: SensorState, bearing_bound_rad: float, grown: Sequence[ConvexPolygon],
                   bearing_noise_rad: float) -> Arc:  # fmt: skip
    """The markers' sector of a lidar (lidar frame): the bearings from its position set to the
    marker sets ``grown`` to hold the markers at every time of a window (review 6), less its
    heading arc, widened by the bearing bound, a sample spacing and twice the per-sample angle
    noise (the head's true angle at the window's first and newest samples is within that noise
    of theirs)."""
    world = hull_of_arcs([bearing_range(sensor.position, p) for p in grown])
    heading = sensor.heading
    return world.shift(Interval(-heading.hi, -heading.lo)).widen(bearing_bound_rad + SAMPLE_SPACING_RAD
                                                                  + 2 * bearing_noise_rad)  # fmt: skip


def turn_for_a_pass(sector: Arc, first_angle_rad: float, direction: int, elapsed_s: float, v_max_mps: float,
                    detector: DetectorConfig) -> float:  # fmt: skip
    """The net turn of the sample angles from a window's first sample (at ``first_angle_rad``,
    ``elapsed_s`` before its newest) that holds a pass over ``sector``: to the sector's far end in
    the sweep's direction; for a sector of the whole circle a whole turn, twice the angle noise
    and how far a marker's bearing may have turned meanwhile (``whole_turn_rad``); inf when the
    sweep's direction is not known."""
    if sector.width >= 2 * math.pi:
        return whole_turn_rad(v_max_mps, elapsed_s, detector.min_range_m, 2 * detector.bearing_noise_rad)
    if direction == 0:
        return math.inf
    # From the window's first sample to the sector's near end, in the sweep's direction.
    entry_rad = sector.hi if direction < 0 else sector.lo
    return ((entry_rad - first_angle_rad) * direction) % (2 * math.pi) + sector.width


#: ``pass_needs(lidar_id, first angle, first time, newest time, sweep direction, clock bound)``:
#: the net turn a window of samples needs to hold a pass over the markers' sector.
PassNeeds = Callable[[str, float, float, float, int, float], float]


def window_with_a_pass(scan: LidarScan, previous: LidarScan | None, pass_needs: PassNeeds,
                       bearing_noise_rad: float) -> LidarScan | None:  # fmt: skip
    """The samples whose candidates hold the bars' (module doc, "Scan-wise"): the scan if the
    sweep passed the markers' sector in it; else the scan after as much of the lidar's previous
    scan as makes a pass (a bar at the revolution's start angle); None if not even both do."""
    short = sweep_short_of_pass(scan, pass_needs)
    if short <= 0.0:
        return scan
    if previous is None or not len(previous) or not len(scan):
        return None
    if float(scan.sample_times_s[0]) - float(previous.sample_times_s[-1]) >= MAX_GAP_S:
        return None  # a break between them: the sweep is not known to be continuous
    # The net turn from each of the previous scan's samples to the scan's first one.
    steps = np.remainder(np.diff(np.append(previous.angles_rad, scan.angles_rad[0])) + math.pi, 2 * math.pi)
    back = np.abs(np.cumsum((steps - math.pi)[::-1])[::-1])
    enough = np.nonzero(back >= short + 2 * SAMPLE_SPACING_RAD + 2 * bearing_noise_rad)[0]
    for start in dict.fromkeys((int(enough[-1]) if enough.size else 0, 0)):
        fields = ("angles_rad", "ranges_m", "quality", "sample_times_s")
        tail = replace(previous, **{name: getattr(previous, name)[start:] for name in fields})
        window = join_sectors([tail, scan])
        if sweep_short_of_pass(window, pass_needs) <= 0.0:
            return window
    return None


def sweep_short_of_pass(window: LidarScan, pass_needs: PassNeeds) -> float:
    """How much more sweep (radians) the window's samples need to hold a pass over the
    markers' sector (<= 0: they hold one; inf: no sweep would)."""
    if len(window) < 2:
        return math.inf
    turn = float(np.sum(np.remainder(np.diff(window.angles_rad) + math.pi, 2 * math.pi) - math.pi))
    first_s, last_s = float(window.sample_times_s[0]), float(window.sample_times_s[-1])
    direction = (turn > 0) - (turn < 0)
    return pass_needs(window.lidar_id, float(window.angles_rad[0]), first_s, last_s, direction,
                      window.time_bound_s) - abs(turn)  # fmt: skip


#: Samples between two looks for a completed pass in a streamed scan (a few degrees of sweep).
PASS_CHECK_SAMPLES = 16


@dataclass
class _Sweep:
    """A lidar's streaming state: its detector, the candidates waiting for the sweep to pass
    the markers' sector, and where the sweep was (``SweepDetector.swept_rad``) at the last fold."""

    detector: SweepDetector
    pending: list[BarDetection] = field(default_factory=list)
    window_start_rad: float = 0.0
    window_start_s: float | None = None  # the time and angle of the window's first sample
    window_start_angle_rad: float = 0.0
    restarts: int = 0  # the detector's breaks already handled
    time_bound_s: float = 0.0  # the largest clock bound of the samples since the last fold


class LabPipeline:
    """Scans of the lab's lidars to guaranteed sets for its omnidirectional robot."""

    def __init__(
        self,
        hardware: Hardware,
        calibration: Calibration,
        detector: DetectorConfig | None = None,
        background_scans: int = 10,
        max_lag_s: float = 1.0,
        localizer_config: LocalizerConfig | None = None,
        restart_outliers: int | None = 1,
    ) -> None:
        """``restart_outliers``: after an empty set, restart from the marker positions that
        every lidar's last scan but at most this many allows (Kieffer et al.'s q-relaxed set
        inversion, ``global_marker_set``); None restarts from the whole field."""
        warm_up()  # the compiled geometry, before the first scan
        self.hardware = hardware
        self.calibration = calibration
        self.lidar_index = {h.lidar_id: k for k, h in enumerate(hardware.lidars)}
        self.detector = detector or DetectorConfig(bar_radius_m=hardware.bar_radius_m)
        self.backgrounds = {h.lidar_id: BackgroundModel(self.detector.bins) for h in hardware.lidars}
        self.background_scans = background_scans
        self.max_lag_s = max_lag_s
        self.field = ConvexPolygon.hull(hardware.field_polygon)
        sensors, models = [], []
        for h in hardware.lidars:
            c = calibration.lidar(h.lidar_id)
            u = c.position_uncertainty_m
            sensors.append(
                SensorState(
                    ConvexPolygon.box(c.x_m - u, c.y_m - u, c.x_m + u, c.y_m + u),
                    Arc.around(c.heading_rad, c.heading_uncertainty_rad),
                )
            )
            # The detector may report clutter, and never reports a scan without the bar as
            # bar-free: a scan with candidates is assumed to hold the bar among them.
            models.append(SensorModel(c.bearing_bound_rad, c.range_bound_m, clutter=True, all_markers_detected=True))
        self.localizer = SetTheoreticLocalizer(
            markers=[self.field],
            sensors=sensors,
            models=models,
            geometry=RobotGeometry(((0.0, 0.0),), hardware.robot_radius_m),
            motion=OmnidirectionalMotion(calibration.max_speed_mps),
            config=localizer_config,
        )
        self.restart_outliers = restart_outliers
        relaxed = calibration.qrelaxed_update
        self.outlier_window = None if relaxed is None else ConstraintWindow(relaxed.outliers, relaxed.window_updates)
        self.sensor_models = tuple(models)
        # The last scan's detections of each lidar, with the oldest detection's time less the
        # scan's clock bound (rounded down): a restart grows them by v_max times the time since.
        self.last_scans: dict[int, tuple[float, list[Detection]]] = {}
        self.time_s: float | None = None
        self.steps = 0
        self.reinitializations = 0
        self.global_restarts = 0
        self.late_updates = 0
        self.too_late = 0
        self.outside_sector = 0
        self.sweep_breaks = 0  # passes cut by a break in a lidar's samples (not folded in)
        self.unswept_scans = 0  # scans not folded in: no window of them holds a pass over the marker
        self._previous_scans: dict[str, LidarScan] = {}  # each lidar's last scan (process), on the OptiTrack clock
        self.empty_events: list[StepStatus] = []
        #: Called with (lidar index, the batch's time, its detections with their motion slack)
        #: for every batch folded: other estimators take the same data (hilloc/live/comparison.py).
        self.fold_listeners: list[Callable[[int, float, list[Detection]], None]] = []
        self._sweeps = {h.lidar_id: _Sweep(SweepDetector(h.lidar_id, self.backgrounds[h.lidar_id], self.detector))
                        for h in hardware.lidars}  # fmt: skip

    def process(self, scan: LidarScan) -> StepResult | None:
        """Fold one scan in; None while that lidar's background is still being learned."""
        if scan.lidar_id not in self.lidar_index:
            raise ValueError(f"scan from unknown lidar {scan.lidar_id!r}; configured: {sorted(self.lidar_index)}")
        background = self.backgrounds[scan.lidar_id]
        scan = self._corrected(scan)
        previous, self._previous_scans[scan.lidar_id] = self._previous_scans.get(scan.lidar_id), scan
        if background.scans_learned < self.background_scans:
            background.learn(scan)
            return None
        window = window_with_a_pass(scan, previous, self._pass_needs, self.detector.bearing_noise_rad)
        if window is None:
            self.unswept_scans += 1
        detections = () if window is None else tuple(detect_bars(window, background, self.detector))
        if not detections and self.outlier_window is not None:
            # A scan with no candidate is a right update that says nothing: it enters the window
            # as the field, so that "the last k updates" are the last k scans (review 5). The
            # field holds the marker at any time, so the entry's time (even past the sets') is moot.
            self.outlier_window.add(self.lidar_index[scan.lidar_id],
                                    WindowEntry(scan.t_end_s, scan.time_bound_s, self.field))  # fmt: skip
        return self._fold(scan.lidar_id, detections, scan.time_bound_s)

    def stream(self, scan: LidarScan) -> StepResult | None:
        """Fold in the next samples of a lidar (a sector of a revolution, or a whole one),
        sector-wise (see the module doc); None while learning or when no sector was passed."""
        if scan.lidar_id not in self.lidar_index:
            raise ValueError(f"scan from unknown lidar {scan.lidar_id!r}; configured: {sorted(self.lidar_index)}")
        background = self.backgrounds[scan.lidar_id]
        if background.scans_learned < self.background_scans:
            background.learn(self._corrected(scan))
            return None
        sweep = self._sweeps[scan.lidar_id]
        sweep.time_bound_s = max(sweep.time_bound_s, scan.time_bound_s)
        scan = self._corrected(scan)
        if sweep.window_start_s is None and len(scan):
            sweep.window_start_s = float(scan.sample_times_s[0])
            sweep.window_start_angle_rad = float(scan.angles_rad[0])
        # The pass is looked for after every block of samples, not only at the scan's end: there
        # the bar's next sweep can hold a cluster open in the sector, every revolution, when the
        # scans end near the bar's bearing (whole revolutions, a node's). One fold per call; a
        # later pass in the same scan waits for the next call.
        result = None
        for closed in sweep.detector.feed_blocks(scan, PASS_CHECK_SAMPLES):
            if sweep.detector.restarts != sweep.restarts:
                # A break in the sweep: the pass being collected is incomplete and is not folded in.
                self.sweep_breaks += sweep.detector.restarts - sweep.restarts
                sweep.restarts, sweep.pending = sweep.detector.restarts, []
                sweep.window_start_rad = sweep.detector.restarted_at_rad
                sweep.window_start_s = sweep.detector.restarted_at_s
                sweep.window_start_angle_rad = sweep.detector.restarted_at_angle_rad
            for detection in closed:
                if self._may_be_marker(scan.lidar_id, detection):
                    sweep.pending.append(detection)
                else:
                    self.outside_sector += 1
            if result is None and self._sector_passed(scan.lidar_id, sweep):
                result = self._fold_pass(scan.lidar_id, sweep)
                sweep.time_bound_s = scan.time_bound_s  # the scan's samples after the pass carry it too
        return result

    def _fold_pass(self, lidar_id: str, sweep: _Sweep) -> StepResult | None:
        """Fold in the candidates of a completed pass; the next window starts here."""
        group, sweep.pending = tuple(sweep.pending), []
        detector = sweep.detector
        sweep.window_start_rad, sweep.window_start_s = detector.swept_rad, detector.time_s
        sweep.window_start_angle_rad = detector.angle_rad
        bound, sweep.time_bound_s = sweep.time_bound_s, 0.0
        return self._fold(lidar_id, group, bound)

    def _grown_markers(
        self, time_s: float, time_bound_s: float = 0.0, since_s: float | None = None
    ) -> tuple[ConvexPolygon, ...]:
        """The marker sets grown to hold the markers at ``time_s`` (before or after the sets'
        time; the gap bounded above, plus a clock bound), and with ``since_s`` at every time
        from ``since_s`` to ``time_s``."""
        state = self.localizer.state
        if self.time_s is None:
            return state.markers
        times = (time_s,) if since_s is None else (time_s, since_s)
        gap = max(_elapsed_at_most(max(t, self.time_s), min(t, self.time_s)) for t in times)
        gap = _plus(gap, time_bound_s)
        markers, _ = self.localizer.motion.propagate(state.markers, state.heading, gap)
        return markers

    def _may_be_marker(self, lidar_id: str, detection: BarDetection) -> bool:
        """False only if the detection, at its own time, provably sees no marker."""
        k = self.lidar_index[lidar_id]
        sensor, e_a = self.localizer.state.sensors[k], self.localizer.models[k].bearing_bound_rad
        seen = sensor.heading.shift(Interval(detection.bearing_rad - e_a, detection.bearing_rad + e_a))
        return any(seen.intersection(bearing_range(sensor.position, p)) is not None
                   for p in self._grown_markers(detection.time_s, self._sweeps[lidar_id].time_bound_s))  # fmt: skip

    def _sector_passed(self, lidar_id: str, sweep: _Sweep) -> bool:
        """Whether the pending candidates hold every candidate of a whole pass over the
        markers' sector (module doc): the sweep since the window's first sample holds one
        (``_pass_needs``), and no open cluster reaches into the sector."""
        if not sweep.pending:
            return False
        detector = sweep.detector
        if any(a in self._sector(lidar_id, detector.time_s, sweep.time_bound_s, sweep.window_start_s)
               for a in detector.open_angles):  # fmt: skip
            return False
        swept = detector.swept_rad - sweep.window_start_rad
        needs = self._pass_needs(lidar_id, sweep.window_start_angle_rad, sweep.window_start_s, detector.time_s,
                                 detector.direction, sweep.time_bound_s)  # fmt: skip
        return swept >= needs

    def _sector(self, lidar_id: str, last_s: float, time_bound_s: float, first_s: float) -> Arc:
        """The marker's sector of the lidar over the times ``first_s`` to ``last_s``."""
        k = self.lidar_index[lidar_id]
        return markers_sector(self.localizer.state.sensors[k], self.localizer.models[k].bearing_bound_rad,
                              self._grown_markers(last_s, time_bound_s, first_s), self.detector.bearing_noise_rad)

    def _pass_needs(self, lidar_id: str, first_angle_rad: float, first_s: float, last_s: float, direction: int,
                    time_bound_s: float) -> float:  # fmt: skip
        """``pass_needs`` (``PassNeeds``) over this robot's marker sets."""
        sector = self._sector(lidar_id, last_s, time_bound_s, first_s)
        elapsed = _plus(_elapsed_at_most(last_s, first_s), time_bound_s)
        return turn_for_a_pass(sector, first_angle_rad, direction, elapsed, self.calibration.max_speed_mps,
                               self.detector)  # fmt: skip

    def fold(self, lidar_id: str, detections: list[BarDetection]) -> StepResult | None:
        """Fold one lidar's detections (times on the lidar's clock, as a detection-only log
        holds them) into the sets; None when there are none."""
        if lidar_id not in self.lidar_index:
            raise ValueError(f"detections from unknown lidar {lidar_id!r}; configured: {sorted(self.lidar_index)}")
        offset = self.calibration.lidar(lidar_id).clock_offset_s
        bound = max((d.time_bound_s for d in detections), default=0.0)
        return self._fold(lidar_id, tuple(replace(d, time_s=d.time_s - offset) for d in detections), bound)

    def _fold(
        self, lidar_id: str, detections: tuple[BarDetection, ...], time_bound_s: float = 0.0
    ) -> StepResult | None:
        """Fold detections already on the OptiTrack clock, their times off by at most
        ``time_bound_s`` (a remote node's clock bound: the marker may have moved v_max times
        that much more; docs/soundness.md, "Sensors on other hosts")."""
        if not detections:
            return None
        # The sets are updated at the newest detection's time; an older one (clutter is in
        # the model, so a scan may hold several, up to a revolution apart) is used with the
        # distance the marker may have moved since, v_max times the time between.
        t = max(d.time_s for d in detections)
        latest = max(detections, key=lambda d: d.time_s)
        newest = latest.time_s if latest.newest_sample_s is None else latest.newest_sample_s
        v_max = self.calibration.max_speed_mps
        self.steps += 1
        index = self.lidar_index[lidar_id]
        measurement = {index: [
            replace(d.as_detection(),
                    motion_slack_m=_moved_at_most(v_max, _plus(_elapsed_at_most(t, d.time_s), time_bound_s)))
            for d in detections
        ]}  # fmt: skip
        oldest = min(d.time_s for d in detections)
        oldest = math.nextafter(oldest - time_bound_s, -math.inf) if time_bound_s > 0 else oldest
        self.last_scans[index] = (oldest, [d.as_detection() for d in detections])
        for listener in self.fold_listeners:
            listener(index, t, measurement[index])
        if self.outlier_window is not None:
            return self._fold_q_relaxed(lidar_id, detections, measurement, t, time_bound_s, newest)
        late_by = self._advance_to(t)
        if late_by == 0.0:
            status = self.localizer.update(measurement)
        elif late_by > self.max_lag_s:
            self.too_late += 1
            return StepResult(self.steps, lidar_id, self.time_s, detections,
                              StepStatus(True), late_by, False, self.localizer.state, newest)  # fmt: skip
        else:
            status = self._late_update(measurement, late_by)
        return StepResult(self.steps, lidar_id, self.time_s, detections, status, late_by,
                          self._restart_if_empty(status), self.localizer.state, newest)  # fmt: skip

    def _fold_q_relaxed(self, lidar_id: str, detections: tuple[BarDetection, ...], measurement: dict,
                        t: float, time_bound_s: float, newest: float) -> StepResult:  # fmt: skip
        """``_fold`` with the calibration's ``[qrelaxed_update]`` (docs/sivia.md, "The q-relaxed
        update over a window"): this update's constraint joins the window (the last k, or each
        lidar's latest), and the set keeps its points in all but q of the window's constraints, each
        grown by v_max times its age and clock bound. A late update needs no going back (the growth
        is symmetric in time)."""
        late_by = self._advance_to(t)
        # Too late for the plain fold, it still enters the window, grown by its age: the window
        # must hold the last k updates for W(k, q) to say anything (review 5).
        if late_by > self.max_lag_s:
            self.too_late += 1
        elif late_by > 0.0:
            self.late_updates += 1
        ((index, dets),) = measurement.items()
        state, window = self.localizer.state, self.outlier_window
        constraint = sensor_constraint(state.sensors[index], self.sensor_models[index], dets)
        window.add(index, WindowEntry(t, time_bound_s, constraint))
        grown = [self.localizer.motion.propagate((e.constraint,), state.heading,
                                                 _plus(_elapsed_at_most(self.time_s, e.time_s), e.time_bound_s))[0][0]
                 for e in window.entries]  # fmt: skip
        status = self.localizer.intersect_markers(
            [window.relaxed(state.markers[0], grown)],
            f"all but {window.outliers} of the last {len(grown)} lidar updates (q-relaxed update)",
        )
        if not status.ok:
            window.clear()
        return StepResult(self.steps, lidar_id, self.time_s, detections, status, late_by,
                          self._restart_if_empty(status), self.localizer.state, newest)  # fmt: skip

    def _restart_if_empty(self, status: StepStatus) -> bool:
        """After an empty set (reported in ``status``), start over from ``_restart_set``;
        whether it did."""
        if status.ok:
            return False
        self.empty_events.append(status)
        self.localizer.reinitialize([self._restart_set()])
        self.reinitializations += 1
        return True

    def _restart_set(self) -> ConvexPolygon:
        """Where the marker can be after an assumption was violated: the field, cut to what
        all lidars' last scans but ``restart_outliers`` of them allow (each scan's age times
        v_max added to its detections' reach); the field when that set is empty."""
        if self.restart_outliers is None or self.time_s is None:
            return self.field
        v_max = self.calibration.max_speed_mps
        moved = {i: _moved_at_most(v_max, _elapsed_at_most(self.time_s, t)) for i, (t, _) in self.last_scans.items()}
        found = global_marker_set(self.localizer.state.sensors, self.sensor_models,
                                  {i: dets for i, (_, dets) in self.last_scans.items()}, self.field,
                                  q=self.restart_outliers, displacement_m=moved)  # fmt: skip
        if found.is_empty:
            return self.field
        self.global_restarts += 1
        return found

    def _advance_to(self, t: float) -> float:
        """Predict the sets forward to ``t`` if it is not older than them (0.0); else leave them
        and return how much older ``t`` is (bounded above, > 0)."""
        if self.time_s is None:
            self.time_s = t
            return 0.0
        if t >= self.time_s:
            self.localizer.predict(_elapsed_at_most(t, self.time_s))
            self.time_s = t
            return 0.0
        return _elapsed_at_most(self.time_s, t)

    def _late_update(self, measurement, late_by: float) -> StepStatus:
        """Fold in detections ``late_by`` seconds older than the sets (see the module doc)."""
        status, folded = fold_late(self.localizer, measurement, late_by)
        self.late_updates += folded
        return status

    def _corrected(self, scan: LidarScan) -> LidarScan:
        """The scan on the OptiTrack clock (the calibration's clock offset removed)."""
        offset = self.calibration.lidar(scan.lidar_id).clock_offset_s
        if offset == 0.0:
            return scan
        return replace(
            scan,
            t_start_s=scan.t_start_s - offset,
            t_end_s=scan.t_end_s - offset,
            sample_times_s=scan.sample_times_s - offset,
        )

"""`hilloc calibrate`: raw logs in, a calibration TOML out (or a check of one against a log)."""

from __future__ import annotations

import datetime
import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TextIO

import numpy as np

from hilloc import __version__
from hilloc.calibration.fit import CalibrationError, LidarFit, Samples, TruthTrack, calibrate_lidar, speed_bound
from hilloc.config import Calibration, Hardware, load_calibration, load_hardware
from hilloc.evaluation.truth import TruthCounts, TruthFilter
from hilloc.live.recording import CONFIG_TOPIC, MOCAP_TOPIC, ReadReport, read_recording
from hilloc.perception.bar_detector import BackgroundModel, DetectorConfig, detect_bars

#: Logs are put one after another on a common time axis, this far apart (s).
_LOG_SPACING_S = 1e6


@dataclass
class Collected:
    hardware: Hardware
    calibration: Calibration
    truth: TruthTrack
    samples: dict[str, list[tuple[float, np.ndarray, np.ndarray]]]
    logs: list[str]
    truth_counts: TruthCounts

    def truth_lines(self) -> list[str]:
        """What the ground truth held and what was left out, and why."""
        lines = self.truth_counts.lines(self.hardware.natnet.robot_body)
        gaps = np.diff(self.truth.times)
        gaps = gaps[gaps < _LOG_SPACING_S / 2]
        if len(gaps):
            lines.append(f"ground truth frames {1000 * np.median(gaps):.1f} ms apart (median), "
                         f"at most {1000 * gaps.max():.0f} ms")  # fmt: skip
        return lines


def collect(logs: list[Path], detector: DetectorConfig | None = None, background_scans: int = 10,
            out: TextIO | None = None) -> Collected:  # fmt: skip
    """Ground truth and each lidar's candidate detections from one or more raw logs."""
    hardware = calibration = None
    times: list[float] = []
    xy: list[tuple[float, float]] = []
    samples: dict[str, list] = {}
    counts = TruthCounts()
    from hilloc.live.status import StatusLine

    progress = StatusLine(out, "calibrate: reading logs", total=len(logs))
    count = 0
    for k, log in enumerate(logs):
        progress.update(k, f"{log} ({count} messages)")
        report = ReadReport()
        messages = read_recording(log, report)
        first = next(messages, None)
        if first is None or first.topic != CONFIG_TOPIC:
            raise CalibrationError(f"{log}: no config record at its start; not a hilloc raw log")
        log_hw = load_hardware(f"{log}#hardware", first.payload["hardware_toml"])
        log_cal = load_calibration(f"{log}#calibration", log_hw, first.payload["calibration_toml"])
        if hardware is None:
            hardware, calibration = log_hw, log_cal
            detector = detector or DetectorConfig(bar_radius_m=hardware.bar_radius_m)
        elif [h.lidar_id for h in log_hw.lidars] != [h.lidar_id for h in hardware.lidars] or (
            log_hw.field_polygon != hardware.field_polygon
        ):
            raise CalibrationError(f"{log}: from another lab than {logs[0]} (lidars or test field differ)")
        shift = k * _LOG_SPACING_S
        backgrounds = {h.lidar_id: BackgroundModel(detector.bins) for h in hardware.lidars}
        had_truth = False
        keep = TruthFilter(hardware.natnet.robot_body)
        for m in messages:
            count += 1
            if count % 2000 == 0:
                progress.update(k, f"{log} ({count} messages)")
            if m.topic == MOCAP_TOPIC:
                pose = m.payload.body(hardware.natnet.robot_body)
                if keep.accept(m.payload.t_received_s, pose):
                    times.append(m.payload.t_received_s + shift)
                    xy.append((pose.x_m, pose.y_m))
                    had_truth = True
            elif m.topic.endswith("/scan"):
                scan = m.payload
                bg = backgrounds[scan.lidar_id]
                if bg.scans_learned < background_scans:
                    bg.learn(scan)
                    continue
                found = detect_bars(scan, bg, detector)
                if found:
                    _add(samples, scan.lidar_id, found, shift)
            elif m.topic.endswith("/detections"):
                lidar_id, _, found = m.payload
                if found:
                    _add(samples, lidar_id, found, shift)
        for name in ("kept", "invalid", "frozen", "out_of_order", "absent"):
            setattr(counts, name, getattr(counts, name) + getattr(keep.counts, name))
        if not had_truth:
            raise CalibrationError(
                f"{log}: no OptiTrack frames of rigid body {hardware.natnet.robot_body!r} that are measurements "
                f"({keep.counts.invalid} invalid, {keep.counts.frozen} frozen): calibration needs ground truth"
            )
    progress.update(len(logs), f"{count} messages, {sum(len(v) for v in samples.values())} scans with detections")
    progress.close()
    order = np.argsort(times, kind="stable")
    track = TruthTrack(np.asarray(times)[order], np.asarray(xy)[order])
    return Collected(hardware, calibration, track, samples, [str(p) for p in logs], counts)


def _add(samples, lidar_id, detections, shift) -> None:
    t = float(np.mean([d.time_s for d in detections])) + shift
    samples.setdefault(lidar_id, []).append(
        (t, np.array([d.bearing_rad for d in detections]), np.array([d.range_m for d in detections]))
    )


def calibrate(logs: list[Path], trim_fraction: float = 0.0, min_samples: int = 50,
              out: TextIO | None = None) -> tuple[Collected, list[LidarFit], float, float]:  # fmt: skip
    data = collect(logs, out=out)
    v_max, jitter = speed_bound(data.truth)
    data.truth = replace(data.truth, max_speed_mps=v_max)
    for line in data.truth_lines():
        if out:
            out.write(line + "\n")
    fits = []
    for h in data.hardware.lidars:
        guess = data.calibration.lidar(h.lidar_id)
        if h.lidar_id not in data.samples:
            raise CalibrationError(f"{h.lidar_id}: no detections in {', '.join(data.logs)}")
        _check_truth_reach(data, h.lidar_id, min_samples, out)
        fit = calibrate_lidar(Samples(h.lidar_id, data.samples[h.lidar_id]), data.truth,
                              (guess.x_m, guess.y_m, guess.heading_rad), min_samples=min_samples,
                              trim_fraction=trim_fraction)  # fmt: skip
        fits.append(fit)
    return data, fits, v_max, jitter


def _check_truth_reach(data: Collected, lidar_id: str, min_samples: int, out: TextIO | None) -> None:
    """How many of a lidar's scans the truth can be used for (over the clock offsets tried):
    a position is used where the truth's reach is at most ``max_reach_m``; say so, and
    refuse with that reason rather than a failed association when too few are."""
    times = np.array([t for t, _, _ in data.samples[lidar_id]])
    usable = max(int(np.isfinite(data.truth.at(times - o)[:, 0]).sum()) for o in np.arange(-0.3, 0.3001, 0.01))
    track = data.truth
    reason = (f"the truth known to within {1000 * track.max_reach_m:.0f} mm (v_max {track.max_speed_mps:.3f} m/s "
              "times the time to the nearer truth frame)")  # fmt: skip
    if out:
        out.write(f"{lidar_id}: {usable} of {len(times)} scans with detections usable, {reason}; "
                  f"{len(times) - usable} left out\n")  # fmt: skip
    if usable < min_samples <= len(times):
        raise CalibrationError(
            f"{lidar_id}: only {usable} of {len(times)} scans with detections have {reason}, need {min_samples}: "
            "the ground truth is too sparse for this log (record longer, or OptiTrack at a higher rate)"
        )


def new_calibration_path(first_log: Path) -> Path:
    """Where a calibration goes without ``--out``: ``calibration/<log name>.toml`` (in the
    project), with ``-2``, ``-3``... rather than over an existing file (the committed
    ``calibration/lab.toml`` is only replaced when ``--out`` names it)."""
    from hilloc.config import default_path

    folder = default_path("calibration")
    candidate = folder / f"{first_log.stem}.toml"
    k = 2
    while candidate.exists():
        candidate = folder / f"{first_log.stem}-{k}.toml"
        k += 1
    return candidate


#: Directions are binned this finely to say how much of a lidar's view the drive covered.
COVERAGE_BIN_DEG = 10.0
COVERAGE_WARN_FRACTION = 0.5


def view_coverage(data: Collected, fit: LidarFit) -> tuple[float, float, float]:
    """(fraction covered, first, last bearing seen in degrees) of the directions from the
    fitted lidar into the test field that the associated detections came from: the bounds
    are measured only where the robot was driven."""
    field = np.asarray(data.hardware.field_polygon, dtype=float)
    # Directions (lab frame) to points sampled densely inside the field's bounding box that
    # lie inside the field: the directions in which the lidar can see the robot at all.
    xs = np.linspace(field[:, 0].min(), field[:, 0].max(), 60)
    ys = np.linspace(field[:, 1].min(), field[:, 1].max(), 60)
    grid = np.array([(x, y) for x in xs for y in ys])
    from hilloc.geometry import ConvexPolygon

    polygon = ConvexPolygon.hull(data.hardware.field_polygon)
    inside = np.array([polygon.contains(tuple(p)) for p in grid])
    bins = int(round(360 / COVERAGE_BIN_DEG))
    seen_dirs = np.arctan2(grid[inside, 1] - fit.y_m, grid[inside, 0] - fit.x_m) - fit.heading_rad
    reachable = set((np.floor((np.degrees(seen_dirs) % 360) / COVERAGE_BIN_DEG).astype(int) % bins).tolist())
    bearings = np.degrees(fit.true_bearings_rad) % 360
    covered = set((np.floor(bearings / COVERAGE_BIN_DEG).astype(int) % bins).tolist()) & reachable
    signed = (bearings + 180) % 360 - 180
    first, last = (float(signed.min()), float(signed.max())) if len(signed) else (math.nan, math.nan)
    return (len(covered) / len(reachable) if reachable else 0.0), first, last


def coverage_warnings(data: Collected, fits: list[LidarFit]) -> list[str]:
    """One line per lidar whose view of the field the drive covered less than half of."""
    lines = []
    for fit in fits:
        fraction, first, last = view_coverage(data, fit)
        if fraction < COVERAGE_WARN_FRACTION:
            lines.append(f"{fit.lidar_id}: the drive covered {100 * fraction:.0f} % of its view of the test field "
                         f"(bearings {first:+.0f} to {last:+.0f} deg seen, in {COVERAGE_BIN_DEG:.0f} deg bins); "
                         "its bounds hold only where the robot went: drive over more of the field")  # fmt: skip
    return lines


def write_toml(path: Path, data: Collected, fits: list[LidarFit], v_max: float, jitter: float,
               trim_fraction: float) -> None:  # fmt: skip
    lines = [
        "# Written by `hilloc calibrate`. Units: metres, degrees, seconds.",
        "",
        "[provenance]",
        'source = "hilloc calibrate: least-squares poses refined to minimax; bounds = largest errors over twice '
        'the half-sample pose spread + order-statistics margin (docs/soundness.md, Calibrated bounds)"',
        "recordings = [" + ", ".join(f'"{log}"' for log in data.logs) + "]",
        f'date = "{datetime.date.today().isoformat()}"',
        f'hilloc_version = "{__version__}"',
        f"trim_fraction = {trim_fraction!r}",
        f"samples = {{ {', '.join(f'{f.lidar_id} = {f.associated}' for f in fits)} }}",
        f"clutter = {{ {', '.join(f'{f.lidar_id} = {f.clutter}' for f in fits)} }}",
        f"trimmed = {{ {', '.join(f'{f.lidar_id} = {f.trimmed}' for f in fits)} }}",
        f"optitrack_jitter_m = {jitter!r}",
        "",
        "[robot]",
        f"max_speed_mps = {v_max!r}",
    ]
    for f in fits:
        lines += [
            "",
            "[[lidars]]",
            f'id = "{f.lidar_id}"',
            f"x_m = {f.x_m!r}",
            f"y_m = {f.y_m!r}",
            f"heading_deg = {math.degrees(f.heading_rad)!r}",
            f"position_uncertainty_m = {f.position_uncertainty_m!r}",
            f"heading_uncertainty_deg = {math.degrees(f.heading_uncertainty_rad)!r}",
            f"bearing_bound_deg = {math.degrees(f.bearing_bound_rad)!r}",
            f"range_bound_m = {f.range_bound_m!r}",
            f"clock_offset_s = {f.clock_offset_s!r}",
        ]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n")
    load_calibration(path, data.hardware)  # what was written reads back


def check(log: Path, calibration_path: Path, out: TextIO | None = None) -> dict[str, float]:
    """The fraction of associated detections outside the calibration's bounds, per lidar."""
    data = collect([log])
    calibration = load_calibration(calibration_path, data.hardware)
    data.truth = replace(data.truth, max_speed_mps=calibration.max_speed_mps)
    fractions = {}
    for h in data.hardware.lidars:
        c = calibration.lidar(h.lidar_id)
        scans = data.samples.get(h.lidar_id, [])
        times = np.array([t for t, _, _ in scans])
        truth = data.truth.at(times - c.clock_offset_s)
        outside = total = 0
        for (_, bearings, ranges), p in zip(scans, truth, strict=True):
            if not np.all(np.isfinite(p)):
                continue
            b = math.atan2(p[1] - c.y_m, p[0] - c.x_m) - c.heading_rad
            r = math.hypot(p[0] - c.x_m, p[1] - c.y_m)
            eb = np.abs((bearings - b + np.pi) % (2 * np.pi) - np.pi)
            er = np.abs(ranges - r)
            k = int(np.argmin(eb / max(c.bearing_bound_rad, 1e-9) + er / max(c.range_bound_m, 1e-9)))
            if eb[k] > 3 * c.bearing_bound_rad or er[k] > 3 * c.range_bound_m:
                continue  # clutter, not the bar
            total += 1
            outside += bool(eb[k] > c.bearing_bound_rad or er[k] > c.range_bound_m)
        fractions[h.lidar_id] = outside / total if total else math.nan
        if out:
            out.write(f"{h.lidar_id}: {outside}/{total} associated detections outside the bounds "
                      f"({100 * fractions[h.lidar_id]:.1f} %)\n")  # fmt: skip
    return fractions


def write_figure(path: Path, fits: list[LidarFit]) -> None:
    """The residuals as a person reads them: per lidar, histograms of the bearing errors
    (degrees) and of the range errors (metres), each with its fitted bound drawn, and both
    errors against range (does the error grow with distance?)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(fits), 4, figsize=(17, 3.4 * len(fits)), squeeze=False)
    for row, f in zip(axes, fits, strict=True):
        e_a, e_r = math.degrees(f.bearing_bound_rad), f.range_bound_m
        bearing, rng = np.degrees(f.bearing_residuals), f.range_residuals
        for ax, values, bound, unit, what in ((row[0], bearing, e_a, "deg", "bearing"),
                                              (row[1], rng, e_r, "m", "range")):  # fmt: skip
            ax.hist(values, bins=40, range=(-1.15 * bound, 1.15 * bound), color="#4a90d9")
            for sign in (-1, 1):
                ax.axvline(sign * bound, color="#d62728", linewidth=2)
            ax.set_title(f"{f.lidar_id}: {what} error, bound ±{bound:.3g} {unit} (red)")
            ax.set_xlabel(f"measured - true {what} ({unit})")
            ax.set_ylabel("detections")
        for ax, values, bound, unit, what in ((row[2], bearing, e_a, "deg", "bearing"),
                                              (row[3], rng, e_r, "m", "range")):  # fmt: skip
            ax.scatter(f.true_ranges_m, values, s=4, color="#4a90d9")
            for sign in (-1, 1):
                ax.axhline(sign * bound, color="#d62728", linewidth=1.5)
            ax.set_title(f"{f.lidar_id}: {what} error against distance")
            ax.set_xlabel("true range (m)")
            ax.set_ylabel(f"{what} error ({unit})")
    fig.suptitle(f"Calibration residuals of {len(fits)} lidars: every associated detection; the bounds (red) "
                 "are what the guarantee assumes", fontsize=13)  # fmt: skip
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)


def write_report(path: Path, data: Collected, fits: list[LidarFit]) -> Path:
    """A Rerun recording of the calibration (the fitted lidar poses and the robot's track on
    the map, the residual plots as an image) and the plots as a PNG next to it, whose path
    is returned."""
    import rerun as rr
    import rerun.blueprint as rrb

    figure = path.with_suffix(".png")
    write_figure(figure, fits)
    rec = rr.RecordingStream("hilloc-calibration", recording_id=path.stem)
    if not rec.is_enabled():
        return figure
    rec.set_sinks(rr.FileSink(str(path)))
    rec.send_blueprint(rrb.Blueprint(rrb.Horizontal(
        rrb.Spatial2DView(name="fitted lidar poses and the robot's track (x right, y up; m)", origin="/",
                          contents="/map/**"),
        rrb.Spatial2DView(name="residuals (bounds in red)", origin="/residuals"),
        column_shares=[1, 2]), collapse_panels=True))  # fmt: skip
    rec.log("map", rr.Transform3D(scale=[1.0, -1.0, 1.0]), static=True)  # lab y up on screen
    rec.log("map/truth_track", rr.LineStrips2D([data.truth.xy], colors=[[200, 200, 200]]), static=True)
    for f in fits:
        tip = [0.3 * math.cos(f.heading_rad), 0.3 * math.sin(f.heading_rad)]
        rec.log(f"map/lidars/{f.lidar_id}", rr.Arrows2D(origins=[[f.x_m, f.y_m]], vectors=[tip], labels=[f.lidar_id],
                                                        colors=[[255, 165, 0]]), static=True)  # fmt: skip
    rec.log("residuals", rr.EncodedImage(path=figure), static=True)
    rec.flush(timeout_sec=30.0)
    rec.disconnect()
    return figure

"""The ``hilloc`` command line."""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence

from hilloc import __version__


def _simulate(args: argparse.Namespace) -> int:
    from hilloc.simulation.run import run_lab_simulation

    summary = run_lab_simulation(steps=args.steps, seed=args.seed, noise=args.noise, out=sys.stdout)
    return 0 if summary.contained_steps == summary.steps and summary.failures == 0 else 1


def _config_check(args: argparse.Namespace) -> int:
    from hilloc.config import ConfigError, missing_ports

    try:
        hardware, calibration = _load_config(args)
    except ConfigError as e:
        print(f"hilloc: {e}", file=sys.stderr)
        return 2
    print(
        f"{hardware.path}: {hardware.lab_name}: {len(hardware.lidars)} lidars, NatNet server "
        f"{hardware.natnet.server}:{hardware.natnet.command_port}, robot body {hardware.natnet.robot_body!r}"
    )
    for lidar in calibration.lidars:
        print(
            f"{calibration.path}: {lidar.lidar_id}: pose ({lidar.x_m:.3f} m, {lidar.y_m:.3f} m, "
            f"{math.degrees(lidar.heading_rad):.2f} deg), e_a {math.degrees(lidar.bearing_bound_rad):.2f} deg, "
            f"e_r {lidar.range_bound_m:.3f} m"
        )
    source = calibration.provenance.get("source", "not recorded")
    print(f"{calibration.path}: v_max {calibration.max_speed_mps:.3f} m/s; source: {source}")
    for lidar in missing_ports(hardware):
        port = next(h.port for h in hardware.lidars if h.lidar_id == lidar)
        print(f"warning: {hardware.path}: {lidar}: port {port} does not exist right now "
              "(lidar unplugged, or the udev rule of hardware/README.md not installed)", file=sys.stderr)  # fmt: skip
    return 0


def _load_config(args: argparse.Namespace):
    from hilloc.config import load_calibration, load_hardware

    hardware = load_hardware(args.hardware or default_path("hardware/lab.toml"))
    calibration = load_calibration(args.calibration or default_path("calibration/lab.toml"), hardware)
    return hardware, calibration


def default_path(relative: str):
    from hilloc.config import default_path

    return default_path(relative)


def _default_viewer() -> str:
    import os

    return "spawn" if os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY") else "none"


def _live(args: argparse.Namespace) -> int:
    from pathlib import Path

    from hilloc.config import ConfigError
    from hilloc.live.service import SessionNameError, run_live, session_paths

    try:
        recordings = Path(args.recordings or default_path("recordings"))
        if recordings.exists() and not recordings.is_dir():
            raise ConfigError(f"--recordings {recordings}: a file, expected a folder for the session's files")
        if args.sim_unplug and not args.sim:
            raise ConfigError("--sim-unplug unplugs an emulated lidar: it needs --sim")
        hardware, calibration = _load_config(args)
        unplug = None
        if args.sim_unplug:
            lidar, at, duration = _unplug_spec(args.sim_unplug, [h.lidar_id for h in hardware.lidars])
            unplug = (lidar, at, duration)
        if args.session:
            session_paths(recordings, args.session)  # refused before any device is opened
    except (ConfigError, SessionNameError) as e:
        print(f"hilloc: {e}", file=sys.stderr)
        return 2
    viewer = args.viewer or _default_viewer()
    summary = run_live(
        hardware, calibration, hardware.path.read_text(), calibration.path.read_text(),
        recordings, args.duration, session=args.session,
        viewer=None if viewer == "none" else viewer, sim=args.sim, unplug=unplug, out=sys.stdout,
        log_part_bytes=int(args.log_part_mb * 2**20), rrd_part_s=60 * args.rrd_part_minutes,
        viewer_url=args.viewer_url,
    )  # fmt: skip
    contained = summary.marker_contained == summary.checked and summary.body_contained == summary.checked
    return 0 if contained and summary.steps > 0 else 1


def _unplug_spec(text: str, lidars: list[str]) -> tuple[str, float, float]:
    from hilloc.config import ConfigError

    try:
        lidar, at, duration = text.split(":")
        at_s, duration_s = float(at), float(duration)
    except ValueError:
        raise ConfigError(f"--sim-unplug: expected LIDAR:AT_S:DURATION_S, got {text!r}") from None
    if lidar not in lidars:
        raise ConfigError(f"--sim-unplug: unknown lidar {lidar!r}; configured: {', '.join(lidars)}")
    return lidar, at_s, duration_s


def _replay(args: argparse.Namespace) -> int:
    from pathlib import Path

    from hilloc.config import ConfigError
    from hilloc.live.service import replay

    logs = [Path(p) for p in args.log]
    for log in logs:
        if not log.is_file():
            print(f"hilloc: {log}: no such file", file=sys.stderr)
            return 2
    out = Path(args.out) if args.out else logs[0].with_name(logs[0].stem + "-replay.rrd")
    try:
        replay(logs if len(logs) > 1 else logs[0], out, args.hardware, args.calibration, out=sys.stdout)
    except (ConfigError, ValueError) as e:
        print(f"hilloc: {e}", file=sys.stderr)
        return 2
    return 0


def _calibrate(args: argparse.Namespace) -> int:
    from pathlib import Path

    from hilloc.calibration.fit import CalibrationError
    from hilloc.calibration.session import (
        calibrate,
        check,
        coverage_warnings,
        new_calibration_path,
        write_report,
        write_toml,
    )
    from hilloc.config import ConfigError

    try:
        if args.check:
            if not args.calibration:
                raise CalibrationError("--check needs --calibration FILE, the calibration to check")
            fractions = check(Path(args.check), Path(args.calibration), out=sys.stdout)
            return 0 if all(f == 0 for f in fractions.values()) else 1
        if not args.logs:
            raise CalibrationError("give one or more raw logs (recordings/<session>.mcap)")
        for log in args.logs:
            if not Path(log).is_file():
                raise CalibrationError(f"{log}: no such file")
        data, fits, v_max, jitter = calibrate([Path(p) for p in args.logs], args.trim_fraction, out=sys.stderr)
        for f in fits:
            pose = f"({f.x_m:.4f} m, {f.y_m:.4f} m, {math.degrees(f.heading_rad):.3f} deg)"
            bounds = f"e_a {math.degrees(f.bearing_bound_rad):.3f} deg, e_r {f.range_bound_m:.4f} m"
            counts = f"{f.associated} samples, {f.clutter} clutter, {f.trimmed} trimmed"
            print(f"{f.lidar_id}: pose {pose}, {bounds}, clock offset {f.clock_offset_s:+.3f} s; {counts}")
        print(f"v_max {v_max:.4f} m/s (OptiTrack jitter {1000 * jitter:.2f} mm)")
        for warning in coverage_warnings(data, fits):
            print(f"warning: {warning}", file=sys.stderr)
        out = Path(args.out) if args.out else new_calibration_path(Path(args.logs[0]))
        write_toml(out, data, fits, v_max, jitter, args.trim_fraction)
        report = out.with_suffix(".report.rrd")
        figure = write_report(report, data, fits)
        print(f"wrote {out}, the report {report} (open with `rerun {report}`) and its plots {figure}")
        if not args.out:
            print(f"to use it: hilloc live --calibration {out} (or copy it over calibration/lab.toml)")
        return 0
    except (CalibrationError, ConfigError) as e:
        print(f"hilloc: {e}", file=sys.stderr)
        return 2


def _valet(args: argparse.Namespace) -> int:
    from hilloc.evaluation.valet import run_valet, summarize

    steps = run_valet(args.steps, args.seed, args.particles, rrd_path=args.rrd)
    for line in summarize(steps):
        print(line)
    if args.rrd:
        print(f"recorded {args.rrd} (open with `rerun {args.rrd}`)")
    return 0 if all(s.set_method.body_contained and s.set_method.heading_contained for s in steps) else 1


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="hilloc",
        description="Guaranteed robot localization from infrastructure lidars (set-membership estimation).",
    )
    parser.add_argument("--version", action="version", version=f"hilloc {__version__}")
    commands = parser.add_subparsers(dest="command", metavar="COMMAND")
    sim = commands.add_parser(
        "simulate",
        help="run the set-theoretic localizer on the simulated lab and print containment and set sizes",
        description="Run the Li et al. localizer on the paper's simulated lab (three lidars, one marker) "
        "and print, per step, whether the sets contain the truth and how large they are.",
    )
    sim.add_argument("--steps", type=_positive_int, default=50, help="number of lidar scans (default: 50)")
    sim.add_argument("--seed", type=int, default=0, help="random seed (default: 0)")
    sim.add_argument(
        "--noise",
        choices=("uniform", "extreme"),
        default="uniform",
        help="noise drawn uniformly inside the bounds, or exactly at them (default: uniform)",
    )
    sim.set_defaults(handler=_simulate)
    config = commands.add_parser("config", help="check the lab's hardware and calibration files")
    config_commands = config.add_subparsers(dest="config_command", metavar="ACTION", required=True)
    check = config_commands.add_parser(
        "check",
        help="validate the files and print what they say",
        description="Validate hardware and calibration files as `hilloc live` reads them; on an error print one "
        "line naming the file and field, and exit with code 2.",
    )
    check.add_argument("--hardware", default=None, help="default: hardware/lab.toml (here, else the project's)")
    check.add_argument("--calibration", default=None,
                       help="default: calibration/lab.toml (here, else in the project's folder)")  # fmt: skip
    check.set_defaults(handler=_config_check)

    live = commands.add_parser(
        "live",
        help="run the localization service: lidars + OptiTrack -> sets, to Rerun and recordings/",
        description="Read the lidars and OptiTrack, estimate guaranteed sets, stream them to the Rerun viewer "
        "and save recordings/<session>.rrd and the raw log recordings/<session>.mcap.",
    )
    live.add_argument("--sim", action="store_true", help="use the emulated lab instead of the devices")
    live.add_argument("--duration", type=_positive_float, default=None,
                      help="seconds to run (default: until Ctrl-C or SIGTERM)")  # fmt: skip
    live.add_argument("--hardware", default=None, help="default: hardware/lab.toml (here, else the project's)")
    live.add_argument("--calibration", default=None,
                      help="default: calibration/lab.toml (here, else in the project's folder)")  # fmt: skip
    live.add_argument("--recordings", default=None,
                      help="folder for the session's files (default: recordings, here or in the project's folder)")
    live.add_argument("--session", default=None,
                      help="session name, a plain name never reused (default: session-<date>-<time>)")
    live.add_argument("--log-part-mb", type=_positive_float, default=512,
                      help="split the raw log into parts of at most this size (default: 512 MB)")
    live.add_argument("--rrd-part-minutes", type=_positive_float, default=5,
                      help="start a new .rrd part this often; the SDK holds memory per part (default: 5)")
    live.add_argument(
        "--viewer",
        choices=("spawn", "connect", "none"),
        default=None,
        help="spawn a Rerun viewer, connect to a running one, or none (default: spawn if there is a screen)",
    )
    live.add_argument("--viewer-url", default=None,
                      help="with --viewer connect: the viewer's address (default: rerun+http://127.0.0.1:9876/proxy)")
    live.add_argument("--sim-unplug", metavar="LIDAR:AT_S:DURATION_S", default=None,
                      help="with --sim: unplug one emulated lidar mid-run")  # fmt: skip
    live.set_defaults(handler=_live)

    rep = commands.add_parser(
        "replay",
        help="run the estimator offline over a raw log and write a new .rrd",
        description="Replay a raw log (recordings/<session>.mcap) through the estimator as fast as it goes; the "
        "same log and config give the same sets, bit for bit.",
    )
    rep.add_argument("log", nargs="+",
                     help="the raw log (.mcap), or the parts of a split one in order (<session>.mcap "
                     "<session>-002.mcap ...)")  # fmt: skip
    rep.add_argument("--out", default=None, help="the .rrd to write (default: <log>-replay.rrd)")
    rep.add_argument("--hardware", default=None, help="override the hardware config recorded in the log")
    rep.add_argument("--calibration", default=None, help="override the calibration recorded in the log")
    rep.set_defaults(handler=_replay)

    cal = commands.add_parser(
        "calibrate",
        help="fit lidar poses, noise bounds, clock offsets and v_max from raw logs with OptiTrack ground truth",
        description="Fit each lidar's pose and its own noise bounds (the largest errors of its associated "
        "detections), its clock offset to OptiTrack and the robot's speed bound, and write a calibration "
        "that `hilloc live` reads. Nothing is written if a check fails.",
    )
    cal.add_argument("logs", nargs="*", help="raw logs (.mcap) with OptiTrack frames and lidar scans or detections")
    cal.add_argument("--out", default=None,
                     help="the TOML to write, overwritten if it exists (default: a new calibration/<first log's "
                     "name>.toml, never over an existing file)")  # fmt: skip
    cal.add_argument(
        "--trim-fraction",
        type=float,
        default=0.0,
        help="drop this fraction of the largest errors from the bounds (default 0: bounds hold on all the data)",
    )
    cal.add_argument("--check", metavar="LOG", default=None, help="check --calibration against a held-out log")
    cal.add_argument("--calibration", default=None, help="with --check: the calibration to check")
    cal.set_defaults(handler=_calibrate)

    valet = commands.add_parser(
        "valet",
        help="the paper's automated-valet simulation: set method vs FastSLAM, one seeded run",
        description="Li et al. 2023, Sec. 6.1-6.2: 21 cameras, a car with 4 identical markers, latent "
        "correspondence; both methods on the same measurements. Prints containment of body and heading and the "
        "metrics m1, m2 per method.",
    )
    valet.add_argument("--steps", type=_positive_int, default=60, help="default: 60 (dt = 0.5 s)")
    valet.add_argument("--seed", type=int, default=0)
    valet.add_argument("--particles", type=_positive_int, default=100, help="FastSLAM particles (default: 100)")
    valet.add_argument("--rrd", default=None, help="also record the run for Rerun (e.g. recordings/valet.rrd)")
    valet.set_defaults(handler=_valet)
    return parser


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}") from None
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text}")
    return value


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive whole number, got {text!r}") from None
    if value <= 0:
        raise argparse.ArgumentTypeError(f"expected a positive whole number, got {value}")
    return value


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    return args.handler(args)


if __name__ == "__main__":
    raise SystemExit(main())

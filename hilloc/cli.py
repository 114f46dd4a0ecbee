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
    relaxed = calibration.qrelaxed_update
    if relaxed is None:
        update = "plain (every lidar update trusted)"
    else:
        n = relaxed.window_updates
        update = f"q-relaxed: all but {relaxed.outliers} of " + (
            "each lidar's latest update" if n is None else f"the last {n} lidar updates")
    print(f"{calibration.path}: tracker update {update}")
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
    from hilloc.live.service import SessionNameError, check_estimators, run_live, session_paths

    try:
        estimators = _estimator_names(args)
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
        hardware_text = hardware.path.read_text()
        if args.sim_robots is not None:
            if not args.sim:
                raise ConfigError("--sim-robots: only with --sim (list real robots as [[robots]] in the hardware file)")
            from hilloc.live.multi_robot import with_sim_robots

            hardware, hardware_text = with_sim_robots(hardware, hardware_text, args.sim_robots)
        if args.transport == "zenoh" and not args.sim and hardware.transport is None:
            raise ConfigError(f"{hardware.path}: transport: missing; --transport zenoh needs a [transport] table "
                              "with the endpoints of the nodes (or try --sim)")  # fmt: skip
        if args.session:
            session_paths(recordings, args.session)  # refused before any device is opened
        check_estimators(hardware, estimators)
    except (ConfigError, SessionNameError, ValueError) as e:
        print(f"hilloc: {e}", file=sys.stderr)
        return 2
    from hilloc.transport.zenoh_bus import TransportError

    viewer = args.viewer or _default_viewer()
    try:
        summary = run_live(
            hardware, calibration, hardware_text, calibration.path.read_text(),
            recordings, args.duration, session=args.session,
            viewer=None if viewer == "none" else viewer, sim=args.sim, unplug=unplug, out=sys.stdout,
            transport=args.transport,
            summary_json=Path(args.summary_json) if args.summary_json else None, sim_rotation_hz=args.sim_rotation_hz,
            log_part_bytes=int(args.log_part_mb * 2**20), rrd_part_s=60 * args.rrd_part_minutes,
            viewer_url=args.viewer_url, estimators=estimators,
        )  # fmt: skip
    except TransportError as e:
        print(f"hilloc: {e}", file=sys.stderr)
        return 2
    contained = summary.marker_contained == summary.checked and summary.body_contained == summary.checked
    return 0 if contained and summary.steps > 0 else 1


def _node(args: argparse.Namespace) -> int:
    import re

    from hilloc.config import ConfigError, load_hardware
    from hilloc.transport import node
    from hilloc.transport.zenoh_bus import TransportError

    try:
        hardware = load_hardware(args.hardware)
        if args.lab is not None and not re.fullmatch(r"[A-Za-z0-9_\-]+", args.lab):
            raise ConfigError(f"--lab: expected an id of letters, digits, '_' or '-', got {args.lab!r}")
        transport = node.node_transport(hardware, args.lab, args.listen, args.connect)
        if args.device == "lidar":
            device = node.lidar_node(hardware, args.id, transport, args.port, args.serial, args.detect)
        else:
            server = None
            if args.server:
                host, _, port = args.server.rpartition(":")
                if not host or not port.isdigit() or not 0 < int(port) < 65536:
                    raise ConfigError(f"--server: expected HOST:PORT, got {args.server!r}")
                server = (host, int(port))
            device = node.natnet_node(hardware, transport, server, args.local_address, tuple(args.body))
        node.run(device, transport, args.duration, sys.stdout)
    except (ConfigError, ValueError, TransportError) as e:
        print(f"hilloc: {e}", file=sys.stderr)
        return 2
    return 0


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
        estimators = _estimator_names(args)
        replay(logs if len(logs) > 1 else logs[0], out, args.hardware, args.calibration, out=sys.stdout,
               out_log=Path(args.out_log) if args.out_log else None,
               summary_json=Path(args.summary_json) if args.summary_json else None,
               estimators=estimators)  # fmt: skip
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
    from hilloc.live.recording import RecordingError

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
    except (CalibrationError, ConfigError, RecordingError) as e:
        print(f"hilloc: {e}", file=sys.stderr)
        return 2


def _probe(args: argparse.Namespace) -> int:
    import json
    from pathlib import Path

    from hilloc.config import ConfigError, load_calibration, load_hardware
    from hilloc.probe import NATNET, run_probe

    try:
        hardware = load_hardware(args.hardware or default_path("hardware/lab.toml"))
        calibration = load_calibration(default_path("calibration/lab.toml"), hardware) if args.sim else None
        known = [h.lidar_id for h in hardware.lidars] + [NATNET]
        unknown = [name for name in args.only or () if name not in known]
        if unknown:
            raise ConfigError(f"--only: unknown device {', '.join(map(repr, unknown))}; configured: {', '.join(known)}")
    except ConfigError as e:
        print(f"hilloc: {e}", file=sys.stderr)
        return 2
    result = run_probe(hardware, calibration, args.seconds, args.only, args.sim, out=sys.stdout)
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(result.as_json(), indent=2) + "\n")
    for failure in result.failures():
        print(f"hilloc probe: {failure}", file=sys.stderr)
    return 1 if result.failures() else 0


def _valet(args: argparse.Namespace) -> int:
    from hilloc.evaluation.valet import run_valet, summarize

    names = tuple(n.strip() for n in args.estimators.split(","))
    unknown = [n for n in names if n not in ("polytope", "fastslam", "ekf")]
    if unknown:
        why = {"ellipsoid": "the car's four markers are identical (latent correspondence), and the ellipsoidal "
               "filter takes data whose marker is known; a sound update over unknown matchings needs one "
               "ellipsoid per matching (not built)"}  # fmt: skip
        print(f"hilloc: valet --estimators: {unknown[0]!r}: "
              + why.get(unknown[0], "unknown; known: polytope, fastslam, ekf"), file=sys.stderr)  # fmt: skip
        return 2
    steps = run_valet(args.steps, args.seed, args.particles, rrd_path=args.rrd, estimators=names)
    for line in summarize(steps):
        print(line)
    if args.rrd:
        print(f"recorded {args.rrd} (open with `rerun {args.rrd}`)")
    return 0 if all(s.set_method.body_contained and s.set_method.heading_contained for s in steps) else 1


def _ellipsoid(args: argparse.Namespace) -> int:
    import json

    from hilloc.simulation.calafiore import monte_carlo, write_rrd

    joint = args.readings == "joint"
    methods = ("robust", "robust_appendix_c", "robust_paper_lc0", "ekf") + (() if joint else ("ekf_matched",))
    labels = {
        "robust": "robust, L_c bounded (guaranteed)",
        "robust_appendix_c": "robust, L_c by Appendix C norm",
        "robust_paper_lc0": "robust, L_c = 0 (paper; not guaranteed)",
        "ekf": "EKF, 99 % ellipsoid (r = 3.5)",
        "ekf_matched": "EKF, Q and R of the true noise, 99 %",
    }
    heading_sd, position_sd = args.p0_sd
    summary, trace = monte_carlo(args.sim, args.seed, args.runs, methods, args.v_max,
                                 (heading_sd**2, position_sd**2, position_sd**2), joint)  # fmt: skip
    print(f"Calafiore 2005 Sec. IV, simulation {args.sim}: {args.runs} runs of 120 s (seeds {args.seed}..), "
          f"nominal top speed {args.v_max} m/s, initial set semi-axes {heading_sd} rad, {position_sd} m, "
          f"readings: {'one datum per time, ||v|| <= 1' if joint else 'one slab each, |v| <= 1'}")  # fmt: skip
    print(f"{'method':42s} {'RMS error (m)':>18s} {'contained':>16s} {'mean tr P':>18s} {'mean area (m2)':>18s} "
          f"{'ms/step':>14s}")  # fmt: skip
    for m in methods:
        mu, sd = summary.mean[m], summary.std[m]
        cells = [
            f"{mu.rms_m:.4f} +- {sd.rms_m:.4f}",
            f"{100 * mu.contained:.1f} +- {100 * sd.contained:.1f} %",
            f"{mu.mean_trace:.4f} +- {sd.mean_trace:.4f}",
            f"{mu.mean_area_m2:.4f} +- {sd.mean_area_m2:.4f}",
            f"{mu.step_ms:.3f} +- {sd.step_ms:.3f}",
        ]
        print(f"{labels[m]:42s} {cells[0]:>18s} {cells[1]:>16s} {cells[2]:>18s} {cells[3]:>18s} {cells[4]:>14s}")
    for m in methods[:3]:
        if summary.faults[m]:
            print(f"{labels[m]}: {summary.faults[m]} measurement faults (datum dropped, prediction carried)")
    if args.json:
        out = {"sim": args.sim, "runs": args.runs}
        for key in ("robust", "ekf"):
            mu = summary.mean[key]
            out[key] = {"rms_m": mu.rms_m, "contained": mu.contained, "step_ms": mu.step_ms}
        with open(args.json, "w") as f:
            json.dump(out, f, indent=2)
            f.write("\n")
    if args.rrd:
        write_rrd(trace, args.rrd, args.sim)
        print(f"recorded the first run to {args.rrd} (open with `rerun {args.rrd}`)")
    # In simulation 2 every noise is inside its bound: the guaranteed filter must always contain the truth.
    return 1 if args.sim == 2 and summary.mean["robust"].contained < 1.0 else 0

def _sivia(args: argparse.Namespace) -> int:
    from hilloc.intervals.run import run_case

    return run_case(args.case, args.eps, args.q, args.json, args.rrd, out=sys.stdout)


def _locate(args: argparse.Namespace) -> int:
    from hilloc.intervals.locate_run import run_locate

    return run_locate(args.map, args.q, args.sim, args.truth, args.rays, args.eps, args.json, out=sys.stdout,
                      log=args.log, lidar_id=args.lidar, scan_index=args.scan, body=args.body)  # fmt: skip


def _count(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 0, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 0, got {value}")
    return value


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
    live.add_argument("--sim-robots", type=_positive_int, default=None, metavar="N",
                      help="with --sim: N robots at once, each its own bar and rigid body (up to 8)")  # fmt: skip
    live.add_argument("--transport", choices=("usb", "zenoh"), default="usb",
                      help="usb: open the devices on this PC (default); zenoh: subscribe to their `hilloc node`s "
                      "(endpoints: the hardware file's [transport]; with --sim, nodes on loopback)")  # fmt: skip
    live.add_argument("--sim-rotation-hz", type=float, default=5.5, metavar="HZ",
                      help="with --sim: the emulated lidars' rotation rate (default 5.5; an A1 turns at 5.5-10)")
    live.add_argument("--summary-json", default=None, metavar="FILE",
                      help='write {"steps", "checked", "contained", "set_age_ms": {"median", "p99"}, '
                           '"step_ms": {"median", "p99"}, "dropped": {...}} to FILE at the end')  # fmt: skip
    _estimators_option(live)
    live.set_defaults(handler=_live)

    node = commands.add_parser(
        "node",
        help="run one device's reader on this host and publish its frames over Zenoh",
        description="Read one lidar (or the OptiTrack stream) on the host it is plugged into and publish its frames "
        "under hilloc/<lab>/lidar/<id>/scan (hilloc/<lab>/mocap/frame) for `hilloc live --transport zenoh`.",
    )
    node_devices = node.add_subparsers(dest="device", required=True)
    node_lidar = node_devices.add_parser("lidar", help="publish one lidar's scans")
    node_lidar.add_argument("--id", required=True, help="the lidar's id in the hardware file")
    node_lidar.add_argument("--port", default=None, help="device path or pyserial URL (default: the hardware file's)")
    node_lidar.add_argument("--serial", default=None, help="expected serial (default: the hardware file's)")
    node_lidar.add_argument("--detect", action="store_true",
                            help="detect the bars here and publish the detections instead of the scans")  # fmt: skip
    node_natnet = node_devices.add_parser("natnet", help="publish OptiTrack frames")
    node_natnet.add_argument("--server", default=None, metavar="HOST:PORT",
                             help="Motive's command address (default: the hardware file's)")  # fmt: skip
    node_natnet.add_argument("--local-address", default=None, help="interface to bind (default: the hardware file's)")
    node_natnet.add_argument("--body", action="append", default=[], metavar="NAME",
                             help="rigid body to publish (repeatable; default: the hardware's robots)")  # fmt: skip
    for device in (node_lidar, node_natnet):
        device.add_argument("--hardware", default="hardware/lab.toml", help="default: hardware/lab.toml")
        device.add_argument("--lab", default=None, help="lab id of the keys (default: [transport] lab_id)")
        device.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                            help="Zenoh endpoint to connect to, e.g. tcp/10.0.0.1:7447 (repeatable; "
                            "default: [transport] connect)")  # fmt: skip
        device.add_argument("--listen", action="append", default=[], metavar="ENDPOINT",
                            help="Zenoh endpoint to listen on (repeatable; default: [transport] listen)")  # fmt: skip
        device.add_argument("--duration", type=float, default=None, help="seconds to run (default: until stopped)")
        device.set_defaults(handler=_node)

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
    rep.add_argument("--out-log", default=None, metavar="OUT.mcap",
                     help="also write a raw log: the input's channels and the recomputed /estimate/step")  # fmt: skip
    rep.add_argument("--summary-json", default=None, metavar="FILE",
                     help="write the summary as JSON (keys in docs/recording-format.md)")  # fmt: skip
    _estimators_option(rep)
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

    probe = commands.add_parser(
        "probe",
        help="open every configured device and show what it delivers (the first thing to run on the lab PC)",
        description="Open the lidars and the OptiTrack feed of the hardware file (or those named with --only) "
        "for a few seconds and print, per lidar, its identity, health, rates, dropped bytes, background and bar "
        "candidates, and for NatNet the server, each rigid body's frames, rate and last pose, and the datagrams "
        "rejected. Exit 0 when every device delivered, 1 when one did not (named), 2 for a bad config.",
    )
    probe.add_argument("--hardware", default=None, help="default: hardware/lab.toml (here, else the project's)")
    probe.add_argument("--seconds", type=float, default=5.0, help="how long to listen (default: 5)")
    probe.add_argument("--only", nargs="+", metavar="NAME", default=None,
                       help="only these devices: lidar ids, and natnet for the OptiTrack feed")  # fmt: skip
    probe.add_argument("--json", metavar="FILE", default=None, help="also write the figures as JSON")
    probe.add_argument("--sim", action="store_true",
                       help="probe the emulated lab instead (lidars at the poses of calibration/lab.toml)")  # fmt: skip
    probe.set_defaults(handler=_probe)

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
    valet.add_argument("--estimators", default="polytope,fastslam", metavar="NAMES",
                       help="from polytope, fastslam, ekf (default: polytope,fastslam, which always run): ekf adds an "
                       "EKF with nearest-neighbour association; not ellipsoid (latent correspondence)")  # fmt: skip
    valet.set_defaults(handler=_valet)

    ell = commands.add_parser(
        "ellipsoid",
        help="Calafiore 2005 Sec. IV: the ellipsoidal set-valued filter vs the EKF, Monte Carlo",
        description="The unicycle with five sonars of Calafiore 2005, Sec. IV: simulation 1 (Gaussian noise) or 2 "
        "(uniform noise polarized in sign). Prints per method the RMS position error, the fraction of steps whose "
        "set contains the true state, mean tr P and position area, and the time per step (mean +- std over runs).",
    )
    ell.add_argument("--sim", type=int, choices=(1, 2), required=True)
    ell.add_argument("--seed", type=int, default=0, help="first seed (default: 0)")
    ell.add_argument("--runs", type=_positive_int, default=10, help="Monte Carlo runs (default: 10)")
    ell.add_argument("--v-max", type=_positive_float, default=0.2, metavar="MPS",
                     help="the nominal path's top speed nu_max, which the paper does not give (default: 0.2); the "
                     "RMS errors scale with how far the path goes from the origin (docs/ellipsoidal.md)")  # fmt: skip
    ell.add_argument("--readings", choices=("each", "joint"), default="each",
                     help="each: every sonar reading its own datum, |v| <= 1 (default); joint: the readings of a "
                     "time one datum with ||v|| <= 1, the paper's D = 0.05 I read literally (no matched-EKF row)")
    ell.add_argument("--p0-sd", type=_positive_float, nargs=2, default=(0.02, 0.05), metavar=("RAD", "M"),
                     help="the initial set's semi-axes in heading and in position, which the paper does not give "
                     "(default: 0.02 rad, 0.05 m); the EKF starts with sigma = semi-axis / 3.5")  # fmt: skip
    ell.add_argument("--json", default=None, help="write the summary as JSON to this file")
    ell.add_argument("--rrd", default=None, help="record the first run for Rerun")
    ell.set_defaults(handler=_ellipsoid)

    sivia = commands.add_parser(
        "sivia",
        help="Kieffer et al. 2000 test cases: guaranteed global localization by masked SIVIA",
        description="Solve one of the paper's test cases (Sec. 6.1-6.3) over [-12, 12]^2 x [0, 2 pi] with 24 "
        "sonars and print the outer approximation (boxes, volume, connected components, whether it holds the "
        "truth). Case 3 without --q increases q from 0 until the set is nonempty (OMNE).",
    )
    sivia.add_argument("--case", type=int, choices=(1, 2, 3), required=True)
    sivia.add_argument("--eps", type=_positive_float, default=0.04, help="bisection precision (default: 0.04)")
    sivia.add_argument("--q", type=_count, default=None, help="outliers tolerated (default: 0; case 3: increase)")
    sivia.add_argument("--json", default=None, metavar="FILE", help="also write the result as JSON")
    sivia.add_argument("--rrd", default=None, metavar="FILE", help="also record room, cones and boxes for Rerun")
    sivia.set_defaults(handler=_sivia)

    locate = commands.add_parser(
        "locate",
        help="guaranteed robot pose from one scan of an onboard lidar in a known room (q-relaxed)",
        description="Find every pose (x, y, theta) in the room consistent with all but q beams of one lidar "
        "scan (people and chair legs are the outliers). Without --q, q grows from 0 until the set is nonempty.",
    )
    locate.add_argument("--map", default="hardware/lab-room.toml", help="room map (default: hardware/lab-room.toml)")
    locate.add_argument("--q", type=_count, default=None, help="beams that may be outliers (default: increase)")
    locate.add_argument("--sim", action="store_true", help="emulate the onboard lidar in the mapped room")
    locate.add_argument("--log", default=None, metavar="FILE", help="take the scan from a raw log (.mcap) instead")
    locate.add_argument("--lidar", default="onboard", help="with --log: the onboard lidar's id (default: onboard)")
    locate.add_argument("--scan", type=_count, default=0, help="with --log: which of its scans (default: 0)")
    locate.add_argument("--body", default="robot", help="with --log: the OptiTrack body giving the truth")
    locate.add_argument("--truth", default="0.8,-1.2,30", metavar="X,Y,DEG", help="with --sim: the robot's pose")
    locate.add_argument("--rays", type=_positive_int, default=36, help="beams used from the scan (default: 36)")
    locate.add_argument("--eps", type=_positive_float, default=0.05, help="bisection precision (default: 0.05)")
    locate.add_argument("--json", default=None, metavar="FILE", help="also write the result as JSON")
    locate.set_defaults(handler=_locate)
    return parser


def _estimators_option(parser: argparse.ArgumentParser) -> None:
    """``--estimators polytope,ellipsoid,ekf`` (hilloc/live/comparison.py)."""
    parser.add_argument(
        "--estimators", default=None, metavar="NAMES",
        help="comma-separated, from polytope, ellipsoid, ekf (default: polytope): run them side by side on the "
        "same detections, each with its own sets in Rerun, containment line in the summary and entry under "
        '"estimators" in --summary-json. The polytope always runs: its sets choose the sweep windows',
    )  # fmt: skip


def _estimator_names(args: argparse.Namespace) -> tuple[str, ...] | None:
    """The parsed --estimators (None when not given); ValueError with a one-line message."""
    from hilloc.live.comparison import parse_estimators

    return None if args.estimators is None else parse_estimators(args.estimators)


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

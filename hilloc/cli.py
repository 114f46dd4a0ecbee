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
    from hilloc.config import ConfigError, load_calibration, load_hardware

    try:
        hardware = load_hardware(args.hardware)
        calibration = load_calibration(args.calibration, hardware)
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
    return 0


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
    check.add_argument("--hardware", default="hardware/lab.toml", help="default: hardware/lab.toml")
    check.add_argument("--calibration", default="calibration/lab.toml", help="default: calibration/lab.toml")
    check.set_defaults(handler=_config_check)
    return parser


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

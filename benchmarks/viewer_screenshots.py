"""Screenshots of the real Rerun viewer showing a `hilloc live --sim` session (run by hand).

    apt-get install xvfb mesa-vulkan-drivers xdotool imagemagick   # Debian, once
    python benchmarks/viewer_screenshots.py [--out docs/figures] [--seconds 25]

Records a session against the emulated lab (lidar2 unplugged for 3 s, so the events panel
has something to say), starts a virtual screen (``Xvfb -extension COMPOSITE``) unless
``--display`` names one, opens the recording in the viewer with software Vulkan
(``WGPU_BACKEND=vulkan``, Mesa's lavapipe: no GPU needed), sizes its window to the screen
and saves ``viewer.png`` (the layout ``hilloc live`` sends), then one screenshot per view
with only that view in the blueprint: ``viewer-map.png``, ``viewer-closeup.png``,
``viewer-events.png``, ``viewer-plots.png``. ``--estimators polytope,ellipsoid,ekf``: the
session runs them side by side and the files are ``viewer-estimators*.png``.
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import rerun.blueprint as rrb

from hilloc.config import default_path, load_calibration, load_hardware
from hilloc.live.comparison import parse_estimators
from hilloc.live.rerun_sink import RerunSink
from hilloc.live.service import run_live

SIZE = (1920, 1080)


def single_views(blueprint: rrb.Blueprint) -> dict[str, rrb.Blueprint]:
    """One blueprint per view of the live layout (same names, origins and framing)."""
    (left, right) = blueprint.root_container.contents
    (lab_map, events) = left.contents
    (closeup, plots) = right.contents
    panel = rrb.TimePanel(timeline="wall_time", state="collapsed")
    return {
        "map": rrb.Blueprint(lab_map, panel, collapse_panels=True),
        "closeup": rrb.Blueprint(closeup, panel, collapse_panels=True),
        "events": rrb.Blueprint(events, panel, collapse_panels=True),
        "plots": rrb.Blueprint(plots, panel, collapse_panels=True),
    }


def screenshot(rrd: Path, blueprint: Path | None, png: Path, display: str, wait_s: float) -> None:
    env = {**os.environ, "DISPLAY": display, "WGPU_BACKEND": "vulkan"}
    files = [str(rrd)] + ([str(blueprint)] if blueprint else [])
    viewer = subprocess.Popen(["rerun", *files], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                              start_new_session=True)  # its own group: `rerun` runs the viewer as a child
    try:
        deadline = time.monotonic() + 60
        window = ""
        while not window and time.monotonic() < deadline:
            time.sleep(1)
            found = subprocess.run(["xdotool", "search", "--name", "Rerun"], env=env, capture_output=True, text=True)
            window = found.stdout.split()[0] if found.stdout.split() else ""
        if window:
            subprocess.run(["xdotool", "windowmove", window, "0", "0"], env=env, check=False)
            subprocess.run(["xdotool", "windowsize", window, str(SIZE[0]), str(SIZE[1])], env=env, check=False)
        time.sleep(wait_s)
        subprocess.run(["xdotool", "mousemove", str(SIZE[0] - 1), str(SIZE[1] - 1)], env=env, check=False)
        time.sleep(1)  # no hover tooltip in the picture
        subprocess.run(["import", "-window", "root", str(png)], env=env, check=True)
        print(f"wrote {png}")
    finally:
        os.killpg(viewer.pid, signal.SIGTERM)
        viewer.wait(timeout=20)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="docs/figures")
    parser.add_argument("--seconds", type=float, default=25.0, help="length of the recorded session")
    parser.add_argument("--display", default=None, help="an X display to use (default: start Xvfb on :99)")
    parser.add_argument("--wait-s", type=float, default=15.0, help="time the viewer gets to load and draw")
    parser.add_argument("--estimators", default=None, help="e.g. polytope,ellipsoid,ekf (hilloc live's option)")
    args = parser.parse_args()
    estimators = parse_estimators(args.estimators) if args.estimators else None
    stem = "viewer-estimators" if estimators else "viewer"
    for tool in ("rerun", "xdotool", "import") + (() if args.display else ("Xvfb",)):
        if shutil.which(tool) is None:
            sys.exit(f"{tool}: not found; see this script's header for what to install")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    hardware_path, calibration_path = default_path("hardware/lab.toml"), default_path("calibration/lab.toml")
    hardware = load_hardware(hardware_path)
    calibration = load_calibration(calibration_path, hardware)
    xvfb = None
    display = args.display
    if display is None:
        display = ":99"
        xvfb = subprocess.Popen(["Xvfb", display, "-screen", "0", f"{SIZE[0]}x{SIZE[1]}x24", "-extension", "COMPOSITE"],
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
        time.sleep(2)
    try:
        with tempfile.TemporaryDirectory() as tmp:
            tmp = Path(tmp)
            run_live(hardware, calibration, hardware_path.read_text(), calibration_path.read_text(), tmp,
                     args.seconds, session="screenshots", sim=True, unplug=("lidar2", 8.0, 3.0),
                     estimators=estimators)  # fmt: skip
            rrd = tmp / "screenshots.rrd"
            screenshot(rrd, None, out / f"{stem}.png", display, args.wait_s)
            for name, blueprint in single_views(RerunSink.blueprint(hardware, estimators or ())).items():
                rbl = tmp / f"{name}.rbl"
                blueprint.save("hilloc", str(rbl))
                screenshot(rrd, rbl, out / f"{stem}-{name}.png", display, args.wait_s)
    finally:
        if xvfb:
            xvfb.terminate()
            xvfb.wait(timeout=10)


if __name__ == "__main__":
    main()

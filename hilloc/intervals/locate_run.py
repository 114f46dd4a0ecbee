"""``hilloc locate``: guaranteed pose of a robot from one scan of its onboard lidar (shell).

``--sim`` renders the room (and chair legs and a walking person as clutter) with the RPLidar
emulator placed on the robot, reads one revolution through the real reader and codec, and
localizes from a subset of its beams. ``--log`` takes the scan from a raw log (the MCAP of
``hilloc live``, docs/recording-format.md) instead, and the truth, if the log has it, from the
OptiTrack frame nearest in time.
"""

from __future__ import annotations

import contextlib
import json
import math
import queue
import time
from pathlib import Path
from typing import TextIO

import numpy as np

from hilloc.intervals.cases import HEADING_PERIOD
from hilloc.intervals.onboard import Beams, MapError, load_room_map, locate, pick_beams

#: Emulator noise and the bounds the localizer assumes (the bounds add the codec's quantization:
#: angles in 1/64 deg, distances in 1/4 mm).
SIM_BEARING_NOISE_RAD = math.radians(0.5)
SIM_RANGE_NOISE_M = 0.02
BEARING_BOUND_RAD = math.radians(0.5 + 1 / 64)
RANGE_BOUND_M = 0.02 + 0.0005
#: The lab robot's radius (hardware/lab.toml [robot] radius_m): its centre keeps this far from walls.
ROBOT_RADIUS_M = 0.12


def _sim_scan(walls, truth: np.ndarray, timeout_s: float = 10.0):
    from hilloc.devices.rplidar.emulator import RPLidarEmulator
    from hilloc.devices.rplidar.reader import RPLidarReader
    from hilloc.simulation.scene import Scene, chair_leg, walking_person
    from hilloc.simulation.world import Pose2D

    pose = Pose2D(float(truth[0]), float(truth[1]), float(truth[2]))
    clutter = (chair_leg((truth[0] + 0.9, truth[1] + 0.4)), chair_leg((truth[0] - 0.6, truth[1] + 1.1)),
               walking_person((truth[0] - 1.5, truth[1] - 0.8), (truth[0] + 0.5, truth[1] - 1.2)))  # fmt: skip
    scene = Scene(room=tuple(walls), robot=lambda t: pose, clutter=clutter)  # the bar is at the lidar: unseen
    emulator = RPLidarEmulator(scene, pose, bytes(16), bearing_bound_rad=SIM_BEARING_NOISE_RAD,
                               range_bound_m=SIM_RANGE_NOISE_M)  # fmt: skip
    emulator.start()
    reader = RPLidarReader("onboard", emulator.url).start()
    scans = []
    try:
        deadline = time.monotonic() + timeout_s
        while len(scans) < 2 and time.monotonic() < deadline:
            with contextlib.suppress(queue.Empty):
                scans.append(reader.frames.get(timeout=0.5))
    finally:
        reader.stop()
        emulator.close()
    if len(scans) < 2:
        raise RuntimeError("the emulated lidar sent no full revolution in time")
    return scans[-1], scene


def _clutter_beams(scene, truth: np.ndarray, beams: Beams, t: float) -> int:
    """Beams whose ray from the truth meets clutter before the walls (outliers of the map)."""
    from hilloc.simulation.scene import Scene

    bare = Scene(room=scene.room, robot=scene.robot, clutter=())
    count = 0
    for bearing in beams.bearing_rad:
        d = truth[2] + bearing
        if scene.ray_cast((truth[0], truth[1]), d, t) < bare.ray_cast((truth[0], truth[1]), d, t) - 1e-6:
            count += 1
    return count


def _log_scan(log: Path, lidar_id: str, index: int, body: str):
    """The ``index``-th scan of ``lidar_id`` in a raw log and the robot body's pose nearest to it."""
    from hilloc.live.recording import MOCAP_TOPIC, ReadReport, read_recording, scan_topic

    report = ReadReport()
    scans, poses = [], []
    for message in read_recording(log, report):
        if message.topic == scan_topic(lidar_id):
            scans.append(message.payload)
        elif message.topic == MOCAP_TOPIC:
            pose = message.payload.body(body)
            if pose is not None and pose.tracking_valid:
                poses.append((message.payload.t_received_s, pose))
    if report.error:
        raise MapError(report.error)
    if index >= len(scans):
        raise MapError(f"{log}: topic {scan_topic(lidar_id)}: has {len(scans)} scans, scan {index} asked for")
    scan = scans[index]
    truth = None
    if poses:
        mid = 0.5 * (scan.t_start_s + scan.t_end_s)
        _, p = min(poses, key=lambda tp: abs(tp[0] - mid))
        truth = np.array([p.x_m, p.y_m, p.heading_rad % (2 * math.pi)])
    return scan, truth


def run_locate(map_path: str, q: int | None, sim: bool, truth_text: str, rays: int, eps: float,
               json_path: str | None, out: TextIO | None = None, log: str | None = None,
               lidar_id: str = "onboard", scan_index: int = 0, body: str = "robot") -> int:  # fmt: skip
    """Localize from one scan; returns 0, 1 when the truth is outside although q >= the clutter
    beams (a broken guarantee), 2 on bad input."""
    path = Path(map_path)
    clutter = None
    try:
        if not path.is_file():
            raise MapError(f"{map_path}: no such file")
        room_file = load_room_map(path.read_text(), map_path)
        if sim == (log is not None):
            raise MapError("give either --sim or --log FILE")
        if sim:
            if room_file.obstacles:
                raise MapError(f"{map_path}: map.obstacles: --sim renders walls only (the emulator's scene has "
                               "no polygon obstacles); remove them or use --log")  # fmt: skip
            x, y, deg = (float(v) for v in truth_text.split(","))
            truth = np.array([x, y, math.radians(deg) % (2 * math.pi)])
            scan, scene = _sim_scan(room_file.walls, truth)
        else:
            if not Path(log).is_file():
                raise MapError(f"{log}: no such file")
            scan, truth = _log_scan(Path(log), lidar_id, scan_index, body)
    except ValueError as e:
        print(f"hilloc: {e}", file=out)
        return 2
    beams = pick_beams(scan.angles_rad, scan.ranges_m, rays, BEARING_BOUND_RAD, RANGE_BOUND_M)
    if sim:
        clutter = _clutter_beams(scene, truth, beams, 0.5 * (scan.t_start_s + scan.t_end_s))
    where = "no truth in the log" if truth is None else \
        f"truth ({truth[0]:g}, {truth[1]:g}, {math.degrees(truth[2]):g} deg)"
    seen = "" if clutter is None else f", {clutter} of them on clutter"
    print(f"{room_file.name}: {room_file.room.size} segments; scan of {len(scan)} samples, {len(beams.range_m)} "
          f"beams used (e_a {math.degrees(BEARING_BOUND_RAD):.3f} deg, e_r {RANGE_BOUND_M:.4f} m){seen}; {where}",
          file=out)  # fmt: skip
    print(f"{'q':>3} {'boxes':>6} {'volume':>10} {'comp':>5} {'truth in':>9} {'time s':>7}  hull", file=out)
    qs = [q] if q is not None else range(len(beams.range_m) // 2 + 1)
    total = 0.0
    for qi in qs:
        start = time.perf_counter()
        paving = locate(room_file.room, beams, qi, eps, robot_radius_m=ROBOT_RADIUS_M)
        seconds = time.perf_counter() - start
        total += seconds
        inside = None if truth is None else paving.contains(truth)
        comps = paving.components(HEADING_PERIOD)
        hull = paving.hull()
        text = "empty" if hull is None else "".join(f"[{a:.2f}, {c:.2f}]" for a, c in zip(*hull, strict=True))
        print(f"{qi:>3} {len(paving.outer_lo):>6} {paving.volume_outer:>10.3e} {comps:>5} {str(inside):>9} "
              f"{seconds:>7.2f}  {text}", file=out)  # fmt: skip
        if not paving.is_empty:
            break
    if json_path:
        Path(json_path).write_text(json.dumps({
            "map": map_path, "eps": eps, "q": qi, "truth_inside": inside, "boxes_outer": len(paving.outer_lo),
            "volume_outer": paving.volume_outer, "components": comps, "time_s": total,
            "beams": int(len(beams.range_m)), "clutter_beams": clutter,
        }, indent=2) + "\n")  # fmt: skip
    broken = inside is False and clutter is not None and qi >= clutter
    return 1 if broken else 0

"""Onboard-lidar localization in a known room: the map file, the beam tests' guarantee, `hilloc locate --sim`."""

import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hilloc.cli import main
from hilloc.intervals.onboard import Beams, MapError, load_room_map, locate
from hilloc.simulation.scene import Scene, chair_leg

MAP = Path(__file__).resolve().parent.parent / "hardware" / "lab-room.toml"
ROOM = load_room_map(MAP.read_text(), str(MAP))
E_A, E_R = math.radians(0.5), 0.02


def test_map_errors_name_the_file_and_field():
    with pytest.raises(MapError, match=r"room.toml: map.colour: unknown key"):
        load_room_map('[map]\ncolour = 1\nwalls = [[0, 0], [1, 0], [1, 1]]\n', "room.toml")
    with pytest.raises(MapError, match=r"room.toml: map.walls: expected a counter-clockwise polygon"):
        load_room_map("[map]\nwalls = [[0, 0], [1, 1], [1, 0]]\n", "room.toml")
    with pytest.raises(MapError, match=r"room.toml: map.obstacles\[0\]: expected a clockwise polygon"):
        load_room_map("[map]\nwalls = [[0, 0], [4, 0], [4, 4], [0, 4]]\nobstacles = [[[1, 1], [2, 1], [2, 2]]]\n",
                      "room.toml")  # fmt: skip
    with pytest.raises(MapError, match=r"room.toml: map.walls\[1\]: expected \[x_m, y_m\]"):
        load_room_map('[map]\nwalls = [[0, 0], "a", [1, 1]]\n', "room.toml")


def synthetic_beams(truth, rng, legs=()):
    """Ray-cast beams from ``truth`` in the mapped room; noise inside the bounds less 1e-6."""
    scene = Scene(room=tuple(ROOM.walls), robot=lambda t: None, clutter=tuple(chair_leg(p) for p in legs))
    scene.cylinders = lambda t: [(x, y, 0.03) for x, y in legs]  # no marker bar in this room
    bearings, ranges = [], []
    for k in range(36):
        true_dir = k * (2 * math.pi / 36) + rng.uniform(-1, 1) * 0.02
        r = scene.ray_cast((truth[0], truth[1]), truth[2] + true_dir, 0.0)
        bearings.append(true_dir + rng.uniform(-1, 1) * (E_A - 1e-6))
        ranges.append(r + rng.uniform(-1, 1) * (E_R - 1e-6))
    return Beams(np.array(bearings), np.array(ranges), E_A, E_R)


@settings(max_examples=8)
@given(st.floats(-2.2, 2.7), st.floats(-2.7, 1.2), st.floats(0, 2 * math.pi), st.integers(0, 2**31 - 1),
       st.integers(0, 2))  # fmt: skip
def test_the_truth_is_inside_with_q_at_least_the_clutter(x, y, th, seed, legs):
    rng = np.random.default_rng(seed)
    truth = np.array([x, y, th])
    clutter = [(x + 0.5 * math.cos(a), y + 0.5 * math.sin(a)) for a in rng.uniform(0, 2 * math.pi, legs)]
    beams = synthetic_beams(truth, rng, clutter)
    paving = locate(ROOM.room, beams, q=2 * legs, eps=0.08, robot_radius_m=0.12)
    assert paving.contains(truth)


def test_locate_through_the_emulator_reader_and_codec(tmp_path, capsys):
    out = tmp_path / "locate.json"
    code = main(["locate", "--map", str(MAP), "--sim", "--q", "4", "--json", str(out)])
    data = json.loads(out.read_text())
    # With q = 4 the half-turn twin (the rectangle's, broken only by the cupboard) may survive too.
    assert code == 0 and data["truth_inside"] is True and 1 <= data["components"] <= 2
    assert data["clutter_beams"] <= 4 and data["volume_outer"] < 1e-2
    assert "hull" in capsys.readouterr().out


def test_locate_from_a_raw_log_with_the_truth_from_optitrack(tmp_path, capsys):
    from hilloc.intervals.locate_run import _sim_scan

    # The frame types as the recorder sees them (they are moving from hilloc/devices/ to hilloc/, issue 10).
    from hilloc.live.recording import MocapFrame, RecordingWriter, RigidBodyPose

    truth = np.array([-1.2, 0.4, math.radians(120)])
    scan, _ = _sim_scan(ROOM.walls, truth)
    log = tmp_path / "onboard.mcap"
    writer = RecordingWriter(log)
    writer.scan(scan)
    mid = 0.5 * (scan.t_start_s + scan.t_end_s)
    body = RigidBodyPose("robot", 1, truth[0], truth[1], truth[2], 0.3, True, 0.0005)
    writer.mocap(MocapFrame(1, mid, mid, mid, (body,)))
    writer.close()
    out = tmp_path / "locate.json"
    code = main(["locate", "--map", str(MAP), "--log", str(log), "--q", "4", "--json", str(out)])
    data = json.loads(out.read_text())
    assert code == 0 and data["truth_inside"] is True
    assert main(["locate", "--map", str(MAP), "--log", str(log), "--scan", "3"]) == 2
    assert "has 1 scans, scan 3 asked for" in capsys.readouterr().out

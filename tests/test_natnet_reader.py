"""The NatNet reader against the Motive emulator: poses, versions, axes, faults, shutdown."""

import math
import time

import pytest

from hilloc.devices.natnet.emulator import EmulatedBody, NatNetEmulator
from hilloc.devices.natnet.protocol import SUPPORTED
from hilloc.devices.natnet.reader import NatNetReader, floor_pose
from hilloc.simulation.scene import Scene


def drain(reader):
    out = []
    while not reader.frames.empty():
        out.append(reader.frames.get_nowait())
    return out


def run(emulator_kwargs=None, reader_kwargs=None, seconds=0.8, during=None):
    emulator = NatNetEmulator(Scene(), **(emulator_kwargs or {}))
    address = emulator.start()
    reader = NatNetReader(address, ("robot",), **(reader_kwargs or {})).start()
    try:
        time.sleep(seconds)
        if during:
            during(emulator, reader)
    finally:
        reader.stop()
        emulator.close()
    return emulator, reader, drain(reader)


def assert_matches_truth(emulator, frames):
    truth = {row[0]: row for row in emulator.truth_log}
    assert frames
    for f in frames:
        _, _, x, y, heading = truth[f.frame_number]
        body = f.body("robot")
        assert body.tracking_valid
        # float32 on the wire: ~1e-7 relative
        assert abs(body.x_m - x) < 1e-6 and abs(body.y_m - y) < 1e-6
        assert abs(math.remainder(body.heading_rad - heading, 2 * math.pi)) < 1e-6


@pytest.mark.parametrize("version", SUPPORTED)
def test_poses_match_for_every_supported_version(version):
    emulator, reader, frames = run({"version": version})
    assert_matches_truth(emulator, frames)
    assert len(frames) > 0.6 * 120 * 0.8  # ~120 Hz
    h = reader.health()
    assert h.server_version == f"{version[0]}.{version[1]}" and h.malformed == 0 and h.frames_missing == 0
    assert not reader.running and not h.connected


def test_z_up_axes():
    emulator, _, frames = run({"up_axis": "z"}, {"up_axis": "z"})
    assert_matches_truth(emulator, frames)


def test_y_up_maps_the_floor_as_the_captured_motive_frame_shows():
    # The Motive 2.1 capture: rigid body at (0.174, 1.447, -0.734), Y up: 1.447 m high.
    x, y, _, height = floor_pose((0.1744466, 1.4471314, -0.7343040), (0.0, 0.0, 0.0, 1.0), "y")
    assert (x, y, height) == pytest.approx((0.1744466, 0.7343040, 1.4471314))


def test_loss_and_malformed_packets_are_counted_and_survived():
    def faults(emulator, _):
        emulator.loss_probability = 0.2
        emulator.malformed_probability = 0.1
        time.sleep(0.8)

    emulator, reader, frames = run(during=faults)
    h = reader.health()
    assert h.frames_missing > 5 and h.malformed > 3
    assert_matches_truth(emulator, frames)


def test_reconnects_after_the_server_falls_silent():
    def outage(emulator, reader):
        emulator.go_silent(1.5)
        time.sleep(1.6)
        drain(reader)
        time.sleep(1.5)

    emulator, reader, frames = run(reader_kwargs={"timeout_s": 0.5}, during=outage)
    h = reader.health()
    assert h.timeouts >= 1 and h.connects >= 2
    assert len(frames) > 60
    assert_matches_truth(emulator, frames)


def test_missing_rigid_body_is_named():
    emulator = NatNetEmulator(Scene(), bodies=(EmulatedBody("robot", 1), EmulatedBody("wand", 2)))
    address = emulator.start()
    reader = NatNetReader(address, ("robto",)).start()
    time.sleep(0.5)
    reader.stop()
    emulator.close()
    assert "natnet.rigid_bodies: 'robto' not streamed by Motive; it has 'robot', 'wand'" in reader.health().last_error
    assert reader.frames.empty()


def test_unreachable_server_is_named():
    reader = NatNetReader(("127.0.0.1", 9), ("robot",), timeout_s=0.3).start()
    time.sleep(0.5)
    reader.stop()
    assert "NatNet server 127.0.0.1:9" in reader.health().last_error
    assert not reader.running


def test_bad_config_is_named():
    with pytest.raises(ValueError, match="natnet.up_axis"):
        NatNetReader(("127.0.0.1", 1510), ("robot",), up_axis="x")
    with pytest.raises(ValueError, match="natnet.rigid_bodies is empty"):
        NatNetReader(("127.0.0.1", 1510), ())
